"""Fixtures shared by several test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def model():
    """The trainer's URDF in a continuous MultibodyPlant: (plant, context, joint permutation)."""
    from pydrake.multibody.plant import MultibodyPlant

    from iras_drake.systems.trainer_plant import joint_permutation, load_trainer_model

    plant = MultibodyPlant(0.0)
    load_trainer_model(plant)
    plant.Finalize()
    return plant, plant.CreateDefaultContext(), joint_permutation(plant)
