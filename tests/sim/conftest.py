import numpy as np
import pytest

from famnn.model.controller import Decision, turn_for


class FixedAction:
    """A test controller that always answers the same action (0 = stop)."""

    def __init__(self, action: int):
        self.action = action

    def decide(self, obs):
        n = obs.x_t.shape[0]
        a = np.full(n, self.action)
        z = np.zeros(n, dtype=np.int64)
        return Decision(
            t_class=z,
            o_class=z,
            activations=np.zeros((n, 5)),
            noise=np.zeros((n, 5)),
            action=a,
            stop=a == 0,
            unfamiliar_t=np.zeros(n, bool),
            unfamiliar_o=np.zeros(n, bool),
            turn_deg=turn_for(a),
        )


@pytest.fixture
def fixed_action():
    return FixedAction
