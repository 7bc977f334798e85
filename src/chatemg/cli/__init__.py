"""The console commands (``chatemg-data``, ``-report``, ``-adapt``, ``-infer``, ``-models``)."""

__all__ = ["adapt"]
