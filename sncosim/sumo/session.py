"""One SUMO simulation per process, driven through libsumo, started from its own SumoConfig.

The only module that starts or stops SUMO. SUMO_HOME is taken from the `sumo` wheel at start
time (never at import time), and the safe options of docs/sumo.md are always set.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

# Defaults are traps (docs/sumo.md): collisions teleport, mingap counts as contact, a stopped ego
# is teleported after 300 s. These options make SUMO report, not repair.
SAFE_OPTIONS = (
    "--collision.action", "warn",
    "--collision.check-junctions", "true",
    "--collision.mingap-factor", "0",
    "--time-to-teleport", "-1",
    "--no-step-log", "true",
    "--no-warnings", "true",
    "--duration-log.disable", "true",
)


# SUMO's sublane model (SL2015) with lanes cut into 0.8 m sublanes: background vehicles change
# lanes laterally over time (maxSpeedLat, 1 m/s by default: 0.1 m per 0.1 s step) instead of
# jumping 3.2 m, and they perceive a vehicle by the sublanes it covers, so a lane-straddling ego
# is seen from both lanes (measured in bench/realism.py, docs/sumo.md). 0 = SUMO's lane model.
LATERAL_RESOLUTION_M = 0.8

EGO_VTYPE_FILE = Path(__file__).resolve().parent.parent / "data" / "ego_vtype.add.xml"


class SumoError(RuntimeError):
    """SUMO refused to start or failed while stepping."""


def sumo_home() -> Path:
    """SUMO's install folder inside the eclipse-sumo wheel (sets SUMO_HOME for child tools)."""
    import sumo

    home = Path(sumo.SUMO_HOME)
    os.environ.setdefault("SUMO_HOME", str(home))
    return home


def sumo_binary(name: str = "sumo") -> Path:
    return sumo_home() / "bin" / name


@dataclass(frozen=True)
class SumoConfig:
    """What one SUMO run needs: the network and demand files, seed and clock (s), SSM output.

    ``label`` names the run in error messages (a scene id). When ``ssm_vehicle`` is set, SUMO's
    SSM device is attached to that vehicle id and writes to ``ssm_file`` (none: discarded).
    ``lateral_resolution_m`` (m) switches on SUMO's sublane model; 0 keeps its lane model.
    """

    network: Path
    route_files: tuple[Path, ...] = ()
    additional_files: tuple[Path, ...] = ()
    seed: int = 1
    step_s: float = 0.1
    begin_s: float = 0.0
    label: str = ""
    ssm_vehicle: str = ""
    ssm_file: str = ""
    lateral_resolution_m: float = LATERAL_RESOLUTION_M

    def command(self) -> list[str]:
        """The SUMO command line: the safe options, the ego's vehicle type, optional SSM."""
        cmd = [
            str(sumo_binary()),
            "-n", str(self.network),
            "--step-length", f"{self.step_s}",
            "--begin", f"{self.begin_s}",
            "--seed", str(self.seed),
            *SAFE_OPTIONS,
        ]
        if self.lateral_resolution_m > 0.0:
            cmd += ["--lateral-resolution", f"{self.lateral_resolution_m}"]
        if self.route_files:
            cmd += ["-r", ",".join(str(p) for p in self.route_files)]
        cmd += ["-a", ",".join([str(EGO_VTYPE_FILE), *(str(p) for p in self.additional_files)])]
        if self.ssm_vehicle:
            cmd += [
                "--device.ssm.explicit", self.ssm_vehicle,
                "--device.ssm.measures", "TTC SGAP TGAP",
                "--device.ssm.trajectories", "true",
                "--device.ssm.range", "60",
                "--device.ssm.file", self.ssm_file or os.devnull,
            ]
        return cmd


@dataclass
class SumoSession:
    """A running libsumo simulation of one SumoConfig. Use as a context manager."""

    config: SumoConfig
    _running: bool = False

    def __enter__(self) -> SumoSession:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> None:
        import libsumo

        sumo_home()
        try:
            libsumo.start(self.config.command())
        except Exception as e:  # libsumo raises its own TraCIException / FatalTraCIError
            raise SumoError(f"SUMO could not start scene {self.config.label}: {e}") from None
        self._running = True

    def step(self) -> None:
        import libsumo

        libsumo.simulationStep()

    @property
    def time(self) -> float:
        import libsumo

        return float(libsumo.simulation.getTime())

    def close(self) -> None:
        if self._running:
            import libsumo

            libsumo.close()
            self._running = False
