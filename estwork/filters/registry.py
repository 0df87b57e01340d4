"""Filters by name: the built-in set and anything registered later."""

from __future__ import annotations

from collections.abc import Callable

from estwork.errors import FilterError
from estwork.filters.base import Filter
from estwork.filters.tuning import SEED_EKF, Tuning

__all__ = ["default_tuning", "make_filter", "names", "register_filter"]

Factory = Callable[[Tuning], Filter]
_FILTERS: dict[str, Factory] = {}
_DEFAULT_TUNINGS: dict[str, Tuning] = {}


def register_filter(name: str, *, default: Tuning | None = None) -> Callable[[Factory], Factory]:
    """Decorator: register ``factory(tuning) -> Filter`` under ``name``."""

    def wrap(factory: Factory) -> Factory:
        _FILTERS[name] = factory
        if default is not None:
            _DEFAULT_TUNINGS[name] = default
        return factory

    return wrap


def names() -> tuple[str, ...]:
    """Registered filter names, sorted."""
    return tuple(sorted(_FILTERS))


def default_tuning(name: str) -> Tuning:
    """The tuning a filter runs with when no ``--config`` is given."""
    _check(name)
    return _DEFAULT_TUNINGS.get(name, Tuning())


def _check(name: str) -> None:
    if name not in _FILTERS:
        msg = f"Unknown filter {name!r}; choose one of {list(names())}."
        raise FilterError(msg)


def make_filter(name: str, tuning: Tuning | None = None) -> Filter:
    """Build the filter ``name`` with ``tuning`` (its default when None)."""
    _check(name)
    return _FILTERS[name](tuning if tuning is not None else default_tuning(name))


@register_filter("ekf", default=SEED_EKF)
def _ekf(tuning: Tuning) -> Filter:
    from estwork.filters.ekf import SeedEkf

    return SeedEkf(tuning, bias=True, lever=False, name="ekf")


@register_filter("ekf-nobias")
def _ekf_nobias(tuning: Tuning) -> Filter:
    from estwork.filters.ekf import SeedEkf

    return SeedEkf(tuning, bias=False, lever=False, name="ekf-nobias")


@register_filter("ekf-lever")
def _ekf_lever(tuning: Tuning) -> Filter:
    from estwork.filters.ekf import SeedEkf

    return SeedEkf(tuning, bias=True, lever=True, name="ekf-lever")


@register_filter("ukf", default=SEED_EKF)
def _ukf(tuning: Tuning) -> Filter:
    from estwork.filters.ukf import SeedUkf

    return SeedUkf(tuning)


@register_filter("eskf")
def _eskf(tuning: Tuning) -> Filter:
    from estwork.filters.eskf import Eskf

    return Eskf(tuning)


@register_filter("ukf-eskf")
def _ukf_eskf(tuning: Tuning) -> Filter:
    from estwork.filters.ukf_eskf import UkfEskf

    return UkfEskf(tuning)
