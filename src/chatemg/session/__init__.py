"""One patient's session: adapt a classifier to a new recording, bundle it, replay a stream
or read a live one."""

__all__ = ["adapt", "bundle", "live", "logged", "stream"]
