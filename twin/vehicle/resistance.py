"""Driving resistances other than the tires' slip forces: aerodynamic drag.

Rolling resistance lives with the tire (a Coulomb torque ``f_r·Fz·R`` at each wheel, see
:mod:`twin.vehicle.tire`), so it uses the simulated normal load and stops exactly at standstill.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AeroParams:
    """Aerodynamic drag ``F = ½·ρ·C_d·A·v²`` against the car's horizontal velocity.

    Parameters
    ----------
    air_density_kg_m3 : float
        ρ, kg/m³: ISA sea level, 15 °C (1.225).
    drag_coefficient : float
        C_d, dimensionless: assumed 0.30, typical of 2010s mid-size sedans (0.27–0.32); no published
        figure for the 2017 MKZ Hybrid was found.
    frontal_area_m2 : float
        A, m²: assumed 0.85 × width × height = 0.85 × 1.864 × 1.476 ≈ 2.34.
    """

    air_density_kg_m3: float = 1.225
    drag_coefficient: float = 0.30
    frontal_area_m2: float = 2.34

    @property
    def drag_coeff_n_s2_m2(self) -> float:
        """½·ρ·C_d·A, N/(m/s)²."""
        return 0.5 * self.air_density_kg_m3 * self.drag_coefficient * self.frontal_area_m2
