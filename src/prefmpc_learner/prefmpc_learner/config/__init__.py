"""The learner's configuration, a leaf: `al_config.ALConfig` (frozen groups: sizes, fit, query,
search, peers; flat names across the groups) and `settings` (each field as a ROS parameter, a
flag of ``prefmpc run`` and ``prefmpc experiment`` and a launch argument, with its
description). Imports nothing of the learner but the registries' tables of names."""
