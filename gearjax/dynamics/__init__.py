"""Dynamics: train configs -> assembly (System, modes, damping) -> ODE model -> ETDRK4 solve -> Simulator.

The operating profiles (`speed.py`) are re-exported here, imported on first use (PEP 562)
so that `gearjax.dynamics.limits` stays light for the command line."""

_SPEED = ("SpeedProfile", "ConstantSpeed", "RampSpeed", "TableSpeed", "FluctuatingSpeed", "LoadProfile",
          "ConstantLoad", "PeriodicLoad", "RandomLoad", "stack_profiles")


def __getattr__(name):
    if name in _SPEED:
        from . import speed

        return getattr(speed, name)
    raise AttributeError(f"module 'gearjax.dynamics' has no attribute {name!r}")


__all__ = list(_SPEED)
