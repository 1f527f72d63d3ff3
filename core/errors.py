"""The one exception hierarchy of Graspling.

Every failure a caller can act on has its own subclass of :class:`GrasplingError`.
Errors about bad input also derive from :class:`ValueError` (or :class:`KeyError`
for missing names) so that code written against the standard library catches
them too. Packages may define further subclasses next to the code that raises
them, but always below :class:`GrasplingError`.
"""

from __future__ import annotations


class GrasplingError(Exception):
    """Root of every error Graspling raises on purpose."""


class InvalidInput(GrasplingError, ValueError):
    """An argument has the wrong shape, dtype, range or content."""


class InvalidConfig(InvalidInput):
    """A configuration value is out of range or of the wrong type."""


# --- clouds and perception -------------------------------------------------
class CloudError(InvalidInput):
    """A point cloud cannot be used as given."""


class EmptyCloud(CloudError):
    """The cloud has no (finite) points left to work on."""


class CloudTooLarge(CloudError):
    """The cloud exceeds the configured maximum number of points."""


class CloudFormatError(CloudError):
    """A cloud file cannot be read or written (missing, unknown format, corrupt)."""


class NoTableFound(GrasplingError):
    """No plane satisfying the table constraints was found in the cloud."""


class DictionaryError(GrasplingError):
    """The visual-word dictionary is missing, unfitted or mismatched."""


# --- learning --------------------------------------------------------------
class NotFitted(GrasplingError, AttributeError):
    """A learner or dictionary was used before it learned anything."""


class UnknownCategory(GrasplingError, KeyError):
    """A category name that the learner or the memory does not know."""

    def __str__(self) -> str:  # KeyError quotes its argument; keep the message readable
        return str(self.args[0]) if self.args else "unknown category"


class EmptyView(InvalidInput):
    """A view (document) with nothing observed in the cues given: no visual words,
    and no grasp terms where those are read too."""


class UnknownTerm(InvalidInput):
    """A grasp term outside the vocabulary (an index past its end, or a bag of terms
    of another vocabulary's length)."""


class DatasetError(InvalidInput):
    """A dataset is empty, malformed or too small for the requested protocol."""


# --- memory ----------------------------------------------------------------
class MemoryStoreError(GrasplingError):
    """Base of the errors of the LevelDB-backed memories."""


class CorruptRecord(MemoryStoreError):
    """A stored value cannot be decoded (truncated, garbled or unknown schema)."""


class StoreLocked(MemoryStoreError):
    """The store is held by another process."""


class StoreClosed(MemoryStoreError):
    """The store was used after it was closed."""


class SchemaMismatch(MemoryStoreError):
    """The store was written by an incompatible version of Graspling."""


class AcquisitionMismatch(MemoryStoreError):
    """The memory holds another run's acquisition (other objects, configuration or seed)."""


class MissingRecord(MemoryStoreError, KeyError):
    """A key that should be in the store is not."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "missing record"


# --- simulation and motion -------------------------------------------------
class SimulationError(GrasplingError):
    """The simulated world cannot do what was asked."""


class ObjectLoadError(SimulationError):
    """An object's mesh or description fails to load."""


class ObjectNotSettled(SimulationError):
    """An object did not come to rest on the table."""


class CameraError(SimulationError):
    """The camera cannot produce the requested view."""


class IKFailure(SimulationError):
    """Inverse kinematics found no joint configuration for the pose."""


class MotionError(SimulationError):
    """A trajectory could not be planned or executed."""


# --- grasping --------------------------------------------------------------
class GraspPlanningError(GrasplingError):
    """No grasp can be planned for the object as given."""


__all__ = [name for name, value in dict(globals()).items()
           if isinstance(value, type) and issubclass(value, GrasplingError)]
