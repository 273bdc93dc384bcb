"""Errors of the wrapper layer: what a behaviour may see from a device."""


class RoboticsError(Exception):
    """Base of every error a device raises on purpose."""


class WorldUnavailable(RoboticsError):
    """The world server does not answer: the body cannot move or sense until it is back."""


class RegistrationError(RoboticsError):
    """The world refused to give this process a body."""


class IdInUse(RegistrationError):
    """Another live process already holds this robot id."""


class ZenohUnreachable(RoboticsError):
    """No Zenoh peer or router could be reached within the start-up time."""


class RadioError(RoboticsError):
    """A radio message cannot be sent."""


class MessageTooLarge(RadioError):
    """An encoded radio message exceeds the radio's size limit."""
