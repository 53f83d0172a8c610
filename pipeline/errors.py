"""The pipeline's input error: a module of its own, so that every part that checks a study
file can raise it without importing the others."""


class StudyError(ValueError):
    """A study file is wrong; the message names the file, the field, the value and the fix."""
