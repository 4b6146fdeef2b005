"""The report's results tables that a task can reproduce, and their values.

A task file names the table it reproduces (``reproduces: "3.2"``); ``pilco report`` of a sweep
then shows the table's row beside the statistics over seeds. The values are the report's
(Tables 3.2-3.4, 3.6, 3.7 and 3.9-3.12): interaction time (the experience the final policy was
learned from), "learned after" (interaction time and trials), success and failure rates over
1,000 test rollouts and the expected long-term cost V(x0), where the table gives them (None
where not).
"""

from __future__ import annotations

from typing import Any, Literal

ReportTable = Literal["3.2", "3.3", "3.4", "3.6", "3.7", "3.9", "3.10", "3.11", "3.12"]

REPORT_TABLES: dict[str, dict[str, Any]] = {
    "3.2": {
        "title": "cart-pole, zero-order hold",
        "interaction_time_s": 46.1,
        "learned_after_s": 22.2,
        "learned_after_trials": 8,
        "success_rate": 0.983,
        "failure_rate": 0.015,
        "V": 8.0,
    },
    "3.3": {
        "title": "cart-pole, first-order hold",
        "interaction_time_s": 57.8,
        "learned_after_s": 17.2,
        "learned_after_trials": 5,
        "success_rate": 0.918,
        "failure_rate": 0.076,
        "V": 10.5,
    },
    "3.4": {
        "title": "cart-pole, position-independent controller (wide start)",
        "interaction_time_s": 53.7,
        "learned_after_s": 17.2,
        "learned_after_trials": 5,
        "success_rate": 0.955,
        "failure_rate": 0.044,
        "V": 15.8,
    },
    "3.6": {
        "title": "cart-pole hardware",
        "interaction_time_s": 17.5,
        "learned_after_s": 17.5,
        "learned_after_trials": 7,
        "success_rate": None,
        "failure_rate": None,
        "V": 8.2,
    },
    "3.7": {
        "title": "cart-pole, quadratic cost (V in the quadratic cost)",
        "interaction_time_s": 46.1,
        "learned_after_s": 22.2,
        "learned_after_trials": 6,
        "success_rate": 0.978,
        "failure_rate": 0.019,
        "V": 13.8,
    },
    "3.9": {
        "title": "Pendubot, one actuator",
        "interaction_time_s": 136.0,
        "learned_after_s": 85.8,
        "learned_after_trials": None,
        "success_rate": 0.94,
        "failure_rate": 0.054,
        "V": None,
    },
    "3.10": {
        "title": "Pendubot, two actuators",
        "interaction_time_s": 192.9,
        "learned_after_s": 40.0,
        "learned_after_trials": 10,
        "success_rate": 0.985,
        "failure_rate": 0.015,
        "V": None,
    },
    "3.11": {
        "title": "cart-double pendulum",
        "interaction_time_s": 98.85,
        "learned_after_s": 84.0,
        "learned_after_trials": None,
        "success_rate": 0.991,
        "failure_rate": 0.009,
        "V": None,
    },
    "3.12": {
        "title": "unicycle (success: stabilised for 30 s; failure: falls)",
        "interaction_time_s": 32.85,
        "learned_after_s": 17.75,
        "learned_after_trials": 23,
        "success_rate": 0.932,
        "failure_rate": 0.068,
        "V": 6.02,
    },
}
