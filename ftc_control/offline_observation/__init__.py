"""Offline observation: a velocity observer over a whole recorded log, faster than real time.

The computation behind ``ftc observe``, in four steps, one module each:

==============  ===========================================================================
read            :mod:`.read` (:func:`read_log`): a :class:`JointLog` (:mod:`.log`) from
                :mod:`.bag_input` (rosbag2 bags) or :mod:`.csv_input` (CSV logs):
                positions, and measured velocities, efforts and torque commands where
                the log has them
estimate        :mod:`.estimate`: the params file's ``velocity_observer`` section
                (:class:`ObserverSettings`), the time base, then one estimator per
                ``observer_type`` (:data:`ESTIMATORS`; :func:`register_estimator` adds one)
write           :mod:`.bag_output`: the estimates and a copy of the input, one bag
end to end      :mod:`.pipeline`: :func:`observe_file`, what the command does
==============  ===========================================================================

``ftc_control.cli.observe`` only parses the command line and prints.
"""
from __future__ import annotations

from ftc_control.offline_observation.bag_input import decode_joint_states, read_bag
from ftc_control.offline_observation.bag_output import (COPY_TOPIC, ESTIMATE_TOPIC,
                                                         write_estimates)
from ftc_control.offline_observation.csv_input import CsvColumns, CsvLog, load_csv, read_csv
from ftc_control.offline_observation.estimate import (ESTIMATORS, Estimates, Estimator,
                                                      ObserverSettings, Samples,
                                                      estimator_for, load_observer_settings,
                                                      observe, plan_summary,
                                                      register_estimator,
                                                      settings_from_values)
from ftc_control.offline_observation.log import JointLog
from ftc_control.offline_observation.read import is_bag, read_log
from ftc_control.offline_observation.pipeline import Outcome, observe_file

__all__ = [
    "JointLog", "is_bag", "read_log", "read_bag", "decode_joint_states",
    "CsvColumns", "CsvLog", "load_csv", "read_csv",
    "ObserverSettings", "settings_from_values", "load_observer_settings",
    "Samples", "Estimator", "ESTIMATORS", "register_estimator", "estimator_for",
    "Estimates", "observe", "plan_summary",
    "COPY_TOPIC", "ESTIMATE_TOPIC", "write_estimates",
    "Outcome", "observe_file",
]
