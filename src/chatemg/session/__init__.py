"""One patient's session: adapt a classifier to a new recording, bundle it with its controller,
replay a stream or read a live one, see it, export it for a controller."""

__all__ = [
    "adapt",
    "bundle",
    "controller",
    "export",
    "export_c",
    "export_onnx",
    "export_spec",
    "live",
    "logged",
    "patient_metrics",
    "stream",
    "view",
]
