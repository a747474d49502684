"""The RL APIs over the simulation: the PettingZoo environment, its observations,
actions, rewards and state, the policy protocol and registry, Gymnasium and TorchRL forms."""
