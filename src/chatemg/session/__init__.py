"""One patient's session: adapt a classifier to a new recording, bundle it, replay a stream
or read a live one, export it for a controller."""

__all__ = [
    "adapt",
    "bundle",
    "export",
    "export_c",
    "export_onnx",
    "export_spec",
    "live",
    "logged",
    "patient_metrics",
    "stream",
]
