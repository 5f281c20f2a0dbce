"""Files in and out: images, textures, layered files, projects, presets.

The names the command line checks its arguments against live here, so that it
need not import the readers and writers of formats a run does not use.
"""

#: the extension of a project file (:mod:`pencilstudio.io.project`)
PROJECT_SUFFIX = ".pencil"
