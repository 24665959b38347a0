"""Signal-source motion: where the source is, as a unit vector in the base frame.

For now a static source, given as joint-style angles (θ1 zenith, θ2 azimuth)
or as a direction vector.  (Moving sources, fading and dropouts: issue 6.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from antenna_es.core.geometry import angles_to_direction, direction_to_angles
from antenna_es.errors import ConfigError


@dataclass(frozen=True)
class SourceParams:
    """A static source.  Give ``theta`` (rad) or ``direction`` (any non-zero vector)."""

    theta: tuple[float, float] | None = (np.pi / 4, np.pi / 2)
    direction: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.direction is not None:
            d = np.asarray(self.direction, dtype=float)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
                raise ConfigError(f'source.direction must be 3 finite numbers, not all zero; got {self.direction!r}')
            object.__setattr__(self, 'theta', None)
        elif self.theta is not None:
            t = np.asarray(self.theta, dtype=float)
            if t.shape != (2,) or not np.all(np.isfinite(t)):
                raise ConfigError(f'source.theta must be 2 finite angles (θ1, θ2) in rad; got {self.theta!r}')
        else:
            raise ConfigError('source needs theta (θ1, θ2) or direction (x, y, z)')

    @property
    def is_static(self) -> bool:
        """True when the direction never changes (callers may compute it once)."""
        return True

    def direction_at(self, t: float = 0.0) -> np.ndarray:
        """Unit direction to the source at time ``t`` (s)."""
        if self.direction is not None:
            d = np.asarray(self.direction, dtype=float)
            return d / np.linalg.norm(d)
        return angles_to_direction(np.asarray(self.theta, dtype=float))

    def angles_at(self, t: float = 0.0) -> np.ndarray:
        """The source's (θ1, θ2) at time ``t``, recovered from its direction."""
        return direction_to_angles(self.direction_at(t))
