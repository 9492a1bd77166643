"""Route planning for multiple UAVs with the Salp Swarm Algorithm (Saxena & Dewangan):
the route problem and cost, optimizers, quintic trajectories, and the checks."""

from .plan import Plan, VehiclePlan, load_plan, save_plan

__all__ = ["Plan", "VehiclePlan", "load_plan", "plan_routes", "save_plan"]


def __getattr__(name: str):
    """`plan_routes` is imported on first use: reading a plan file loads no compiled kernels
    (numba) and no scipy."""
    if name == "plan_routes":
        from .multi import plan_routes

        return plan_routes
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
