"""Safety between planner and controller: clearance floor, sensor-loss failsafe, ceiling, rate limits."""

from companion.safety.monitor import STATES, Safety, SafetyConfig, SafetyDecision, speed_scale, speed_to_fly

__all__ = ["STATES", "Safety", "SafetyConfig", "SafetyDecision", "speed_scale", "speed_to_fly"]
