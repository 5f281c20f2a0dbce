"""One-off jobs for the full-resolution worker: each takes a snapshot of the
document now and returns a ``job(pipeline)`` to run on the worker thread."""

from __future__ import annotations

import dataclasses

from pencilstudio import engine
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Sources
from pencilstudio.gui.document import Document


def snapshot(document: Document) -> tuple[Sources, Params]:
    """The sources and parameters as they are now (the paint layer copied, as
    strokes keep changing it in place)."""
    sources = document.sources()
    if sources.rho_paint is not None:
        sources = dataclasses.replace(sources, rho_paint=sources.rho_paint.copy())
    return sources, document.params


def export_drawing(document: Document, path):
    from pencilstudio.io.images import save_image

    sources, params = snapshot(document)

    def job(pipeline):
        save_image(path, engine.render(sources, params, ("drawing",), pipeline=pipeline)["drawing"])
        return path

    return job


def object_copies(document: Document) -> tuple:
    """The objects with copies of their masks (the brush paints them in place)."""
    return tuple(dataclasses.replace(o, mask=o.mask.copy()) for o in document.objects)


def export_layers(document: Document, path):
    """The layers, with the visible objects' masks as hidden layers."""
    from pencilstudio.io.layers import write_layers

    sources, params = snapshot(document)
    objects = object_copies(document)

    def job(pipeline):
        write_layers(path, engine.layer_stack(sources, params, objects=objects, pipeline=pipeline))
        return path

    return job


def full_rho(document: Document):
    """The composed rho at full resolution (None when it is 1 everywhere)."""
    sources, params = snapshot(document)
    return lambda pipeline: engine.render(sources, params, ("rho",), pipeline=pipeline)["rho"]


def save_project(document: Document, path):
    """Save photo, parameters, hand paint and objects as a project file."""
    from pencilstudio.io.project import save_project

    sources, params = snapshot(document)
    photo, name, objects = document.photo_bytes, document.photo_name, object_copies(document)

    def job(pipeline):
        project = engine.project_from(photo, name, params, sources.rho_paint, objects)
        drawing = engine.render(sources, params, ("drawing",), pipeline=pipeline)["drawing"]
        save_project(path, project, drawing=drawing)
        return path

    return job
