"""Dynamics: train configs -> assembly (System, modes, damping) -> ODE model -> ETDRK4 solve -> Simulator."""
