"""The error log: a fault's details for a bug report, in the data folder."""

import pencilstudio
from pencilstudio import errorlog


def fault(message="boom"):
    try:
        raise RuntimeError(message)
    except RuntimeError as error:
        return error


def test_a_fault_is_written_with_what_was_made_the_versions_and_the_traceback(data_dir):
    error = fault()
    reason = errorlog.internal_reason(error, {"making": "the drawing", "photo": "40 x 30 px"})
    path = data_dir / "logs" / "pencilstudio.log"
    assert reason == f"an error inside PencilStudio (the details are in {path})"
    log = path.read_text()
    assert "making: the drawing" in log and "photo: 40 x 30 px" in log
    assert f"PencilStudio {pencilstudio.__version__}" in log and "OpenCV" in log
    assert "Traceback" in log and "RuntimeError: boom" in log and "def fault" not in log
    assert "in fault" in log  # (the frame that raised)


def test_the_same_fault_again_is_one_more_line_and_another_is_written_in_full(data_dir):
    errorlog.record(fault())
    errorlog.record(fault(), {"making": "the preview"})
    log = (data_dir / "logs" / "pencilstudio.log").read_text()
    assert log.count("Traceback") == 1
    assert log.rstrip().endswith("the same error again (making: the preview)")
    errorlog.record(fault("another"))
    log = (data_dir / "logs" / "pencilstudio.log").read_text()
    assert log.count("Traceback") == 2 and "RuntimeError: another" in log


def test_a_full_log_starts_again_keeping_the_older_part(data_dir, monkeypatch):
    monkeypatch.setattr(errorlog, "MAX_BYTES", 100)
    errorlog.record(fault("first"))
    errorlog.record(fault("second"))
    logs = data_dir / "logs"
    assert "first" in (logs / "pencilstudio.log.1").read_text()
    assert "first" not in (logs / "pencilstudio.log").read_text()


def test_an_unwritable_log_still_gives_the_reason(data_dir):
    data_dir.mkdir(parents=True)
    (data_dir / "logs").write_text("a file where the folder should be")
    assert errorlog.record(fault()) is None
    assert errorlog.internal_reason(fault()) == "an error inside PencilStudio (RuntimeError: boom)"
