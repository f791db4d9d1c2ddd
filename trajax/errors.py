"""Errors trajax reports to users as one line (exit status 2 on the command line)."""


class ConfigError(ValueError):
    """A bad input: the message names the file or config key and what is wrong with it."""


class UnreachableError(ConfigError):
    """A route point the arm cannot reach (the message names the first such point and by how much)."""


class NoClosedFormIK(ConfigError):
    """The robot's geometry is outside the closed-form inverse-kinematics class."""
