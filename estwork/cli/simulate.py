"""``estwork simulate SCENARIO -o OUT``: fly a scenario and record IMU, delayed pose and truth."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from estwork.cli.options import MAX_SIM_DURATION_S, MIN_SIM_DURATION_S, LazyChoices, positive_seconds, seed
from estwork.cli.sample import is_estwork_log, output_format, save_formats

if TYPE_CHECKING:
    from estwork.sim.params import ScenarioParams

__all__ = ["add_arguments", "run"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``simulate``."""
    p.add_argument(
        "scenario",
        help="shipped scenario (t3_1_hover, t3_2_wind, t3_3_gust, figure8, step_climb, two_sensors) or TOML",
    )
    p.add_argument(
        "-o", "--out", type=Path, required=True, help="output bag, bag folder, .mcap or EuRoC folder"
    )
    p.add_argument(
        "--format",
        choices=LazyChoices(save_formats),
        default=None,
        metavar="FORMAT",
        help="output format: %(choices)s (default: ros1 for .bag, mcap for .mcap, ros2 for a bare name)",
    )
    p.add_argument("--seed", type=seed, help="noise seed (default: the scenario's)")
    p.add_argument(
        "--duration",
        type=positive_seconds(MIN_SIM_DURATION_S, MAX_SIM_DURATION_S),
        metavar="S",
        help=f"flight length [s], {MIN_SIM_DURATION_S:g} to {MAX_SIM_DURATION_S:g} (default: the scenario's)",
    )
    p.add_argument("--force", action="store_true", help="replace an existing output")


def scenario_from_args(args: argparse.Namespace, base: ScenarioParams | None = None) -> ScenarioParams:
    """The scenario ``args.scenario`` (shipped name or TOML) with ``--seed`` / ``--duration`` applied.

    Args:
        args: Parsed options (``scenario``, ``seed``, ``duration``).
        base: The scenario to apply the options to instead of ``args.scenario`` (``fly --from``).

    Warns:
        ScenarioWarning: The scenario's gust starts at or after the end of the flight.

    Raises:
        ConfigError: The scenario is unknown or an option makes it invalid.
    """
    from dataclasses import replace

    from estwork.errors import ConfigError
    from estwork.sim import load_scenario
    from estwork.sim.scenario import warn_unfelt_wind

    sc = base if base is not None else load_scenario(args.scenario)
    try:
        if args.seed is not None:
            sc = replace(sc, seed=args.seed)
        if args.duration is not None:
            sc = replace(sc, duration_s=args.duration)
    except ValueError as err:
        msg = f"Invalid option: {err}"
        raise ConfigError(msg) from None
    warn_unfelt_wind(sc)
    return sc


def run(args: argparse.Namespace) -> int:
    """Simulate and write the log."""
    from estwork.cli.libraries import loading_libraries

    with loading_libraries(args):
        from estwork.cli import progress_enabled
        from estwork.io import save
        from estwork.io.progress import progress_bar
        from estwork.jit import start_numba
        from estwork.outputs import check_output
        from estwork.sim.simulate import simulate

        start_numba()

    scenario_file = Path(args.scenario)
    inputs = [scenario_file] if scenario_file.exists() else []
    check_output(args.out, inputs=inputs, force=args.force, kind="log", recognise=is_estwork_log)
    fmt = output_format(args.out, args.format)
    sc = scenario_from_args(args)
    tick, close = progress_bar(
        round(sc.duration_s * sc.imu.rate_hz), progress_enabled(args), f"simulate {sc.name}"
    )
    try:
        result = simulate(sc, tick=tick)
    finally:
        close()
    path = save(result.log, args.out, format=fmt, overwrite=args.force)
    log = result.log
    print(
        f"wrote {path} ({fmt}): {sc.name}, {sc.duration_s:g} s, seed {sc.seed}: {len(log.imu)} IMU samples, "
        f"{len(log.pose)} poses {sc.pose.delay_s:g} s late, "
        + "".join(
            f"{len(e.frame)} on {e.topic} {p.delay_s:g} s late, "
            for e, p in zip(log.extra_poses, sc.extra_poses, strict=True)
        )
        + "truth"
    )
    return 0
