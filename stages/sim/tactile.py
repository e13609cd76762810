"""Simulated BioTac fluid pressure P_DC and the paper's contact classifier t(.).

Model (``shared/reference/biotac_ycb_contact_facts.md`` §1.3):

1. force: F_n = sum of PyBullet normal forces on the ``<finger>_biotac_skin`` link from bodies
   other than the robot. Contacts on any other link (the BioTac base, the phalanges, the palm)
   are invisible: the sensor is the fluid under the skin only;
2. static gain: P* = k F_n, k = 2.6 kPa/N (an ESTIMATE: 1 / pad area 3.8 cm^2);
3. first-order lag with tau = 50 ms (skin and fluid viscoelasticity; ESTIMATE), integrated
   exactly at every physics step;
4. sampled at 100 Hz: raw = round((baseline + P + n) / 36.5 Pa), n ~ N(0, (0.5 count)^2),
   clipped to the 12-bit range (36.5 Pa/bit: SynTouch manual [S1]; sigma: measured [S4]);
5. tare before closing (mean of no-contact samples), and the lab's classifier [S2]: contact when
   the tared value exceeds 10 counts (365 Pa) for 10 consecutive samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p


@dataclass(frozen=True)
class BioTacConfig:
    """Parameters of the P_DC model."""

    gain_pa_per_newton: float = 2600.0
    """k, Pa/N (ESTIMATE, plausible 1-10 kPa/N)."""
    time_constant: float = 0.05
    """tau, s (ESTIMATE, 10-100 ms)."""
    pascal_per_count: float = 36.5
    """ADC resolution of P_DC (SynTouch manual)."""
    noise_counts: float = 0.5
    """Std of the per-sample noise, counts (measured on a raw log, facts [S4])."""
    baseline_counts: tuple[float, ...] = (2150.0, 2420.0, 1973.0, 2695.0)
    """Resting raw values per finger (index, middle, ring, thumb); facts: 1973-2695."""
    max_count: int = 4095
    threshold_counts: int = 10
    """Tared P_DC must exceed this (strictly): 10 counts = 365 Pa (paper p_c)."""
    consecutive_samples: int = 10
    """... for this many consecutive 100 Hz samples (paper §IV-D)."""


class BioTacArray:
    """The four BioTacs of one robot body in one PyBullet client.

    Call :meth:`physics_step` after every ``p.stepSimulation`` and :meth:`sample` at the control
    rate. Pressures in Pa, counts as raw ADC integers, finger order index, middle, ring, thumb.
    ``client`` and ``robot``: PyBullet's client and robot body (None on another engine, whose
    world gives :meth:`physics_step` the skins' forces).
    """

    def __init__(
        self,
        client: int | None,
        robot: int | None,
        skin_links: list[int],
        time_step: float,
        config: BioTacConfig | None = None,
        seed: int = 0,
    ):
        self.client, self.robot, self.skin_links = client, robot, list(skin_links)
        self.config = config or BioTacConfig()
        self.time_step = time_step
        self._decay = math.exp(-time_step / self.config.time_constant)
        self._rng = np.random.default_rng(seed)
        self.pressure = np.zeros(len(skin_links))  # P, Pa above baseline (the lag's state)
        self.tare_counts = np.zeros(len(skin_links))

    def skin_normal_forces(self) -> np.ndarray:
        """(4,) N: normal force on each skin link from bodies other than the robot."""
        forces = np.zeros(len(self.skin_links))
        for k, link in enumerate(self.skin_links):
            for contact in p.getContactPoints(
                bodyA=self.robot, linkIndexA=link, physicsClientId=self.client
            ):
                if contact[2] != self.robot:
                    forces[k] += contact[9]
        return forces

    def physics_step(self, forces: np.ndarray | None = None) -> None:
        """Advance the lag by one physics step with the current skin forces (or given ones)."""
        forces = self.skin_normal_forces() if forces is None else np.asarray(forces, float)
        target = self.config.gain_pa_per_newton * forces
        self.pressure = target + (self.pressure - target) * self._decay

    def sample(self) -> np.ndarray:
        """(4,) int raw P_DC counts now, with noise and quantisation."""
        c = self.config
        noise = self._rng.normal(0.0, c.noise_counts * c.pascal_per_count, len(self.pressure))
        raw = np.round(
            (np.asarray(c.baseline_counts) * c.pascal_per_count + self.pressure + noise)
            / c.pascal_per_count
        )
        return np.clip(raw, 0, c.max_count).astype(int)

    def set_tare(self, samples: np.ndarray) -> None:
        """Tare from no-contact raw samples (N, 4): their mean becomes zero."""
        self.tare_counts = np.asarray(samples, float).mean(axis=0)

    def tared(self, raw: np.ndarray) -> np.ndarray:
        """(4,) tared counts (float) of raw samples."""
        return np.asarray(raw, float) - self.tare_counts


class ContactClassifier:
    """t(.): per finger, contact once the tared P_DC has exceeded the threshold for
    ``consecutive_samples`` samples in a row; it stays latched until :meth:`reset`."""

    def __init__(self, n_fingers: int = 4, config: BioTacConfig | None = None):
        self.config = config or BioTacConfig()
        self.run_length = np.zeros(n_fingers, dtype=int)
        self.contact = np.zeros(n_fingers, dtype=bool)

    def reset(self) -> None:
        self.run_length[:] = 0
        self.contact[:] = False

    def release(self, finger: int) -> None:
        """Clear ``finger``'s latched contact and its run of samples (a touch that was not the
        object's: the classifier watches that finger afresh)."""
        self.run_length[finger] = 0
        self.contact[finger] = False

    def update(self, tared_counts: np.ndarray) -> np.ndarray:
        """Feed one 100 Hz sample (4,) of tared counts; returns the (4,) bool contact flags."""
        over = np.asarray(tared_counts) > self.config.threshold_counts
        self.run_length = np.where(over, self.run_length + 1, 0)
        self.contact |= self.run_length >= self.config.consecutive_samples
        return self.contact.copy()
