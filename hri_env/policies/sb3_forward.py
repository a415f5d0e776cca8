"""The deterministic action of an SB3 actor-critic MLP in numpy, for deciding in deployment.

A batch-1 forward through SB3's policy object costs about 0.6 ms on the project's
machine, most of it torch's per-call overhead (dispatch, autograd bookkeeping, the
feature extractor's dict of modules): more than the whole rest of the decision path
(``docs/hardware.md``, "Decision latency"). The same network as numpy matrix products
takes a few tens of microseconds. :meth:`NumpyActor.of` copies the weights of the
policies it can reproduce exactly (PPO and A2C: flattened Dict features, a
``Sequential`` of ``Linear`` and Tanh or ReLU layers, a linear action head) and gives
None for anything else (SAC, DQN, custom extractors), which keep the torch forward.
It computes in float32, as torch does; tests match it to SB3's own action.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hri_env.observation import observation_values

Activation = Callable[[NDArray[np.float32]], NDArray[np.float32]]


def _relu(x: NDArray[np.float32]) -> NDArray[np.float32]:
    return np.maximum(x, np.float32(0.0))


class NumpyActor:
    """The deterministic action of an actor-critic policy's actor, in numpy.

    Args:
        keys: The observation keys in the order the feature extractor concatenates them.
        layers: (weight (out, in), bias (out,), activation) per hidden layer.
        head: (weight, bias) of the action layer.
        discrete: Whether the action is the arg max of the head (a categorical policy)
            rather than its output (the Gaussian's mean).
    """

    def __init__(
        self,
        keys: tuple[str, ...],
        layers: list[tuple[NDArray[np.float32], NDArray[np.float32], Activation]],
        head: tuple[NDArray[np.float32], NDArray[np.float32]],
        discrete: bool,
    ) -> None:
        self.keys = keys
        self.layers = layers
        self.head = head
        self.discrete = discrete

    @classmethod
    def of(cls, policy: Any) -> NumpyActor | None:
        """The numpy actor of an SB3 policy, or None when its structure is not the plain one."""
        import torch.nn as nn
        from stable_baselines3.common.distributions import (
            CategoricalDistribution,
            DiagGaussianDistribution,
        )
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.torch_layers import CombinedExtractor

        if not isinstance(policy, ActorCriticPolicy) or policy.squash_output:
            return None
        extractor = policy.pi_features_extractor
        if not isinstance(extractor, CombinedExtractor) or not all(
            isinstance(module, nn.Flatten) for module in extractor.extractors.values()
        ):
            return None
        if not isinstance(policy.action_dist, DiagGaussianDistribution | CategoricalDistribution):
            return None
        activations: dict[type, Activation] = {nn.Tanh: np.tanh, nn.ReLU: _relu}
        layers: list[tuple[NDArray[np.float32], NDArray[np.float32], Activation]] = []
        modules = list(policy.mlp_extractor.policy_net)
        for linear, activation in zip(modules[::2], modules[1::2], strict=False):
            if not isinstance(linear, nn.Linear) or type(activation) not in activations:
                return None
            weight, bias = _weights(linear.weight), _weights(linear.bias)
            layers.append((weight, bias, activations[type(activation)]))
        if len(modules) != 2 * len(layers) or not isinstance(policy.action_net, nn.Linear):
            return None
        head = (_weights(policy.action_net.weight), _weights(policy.action_net.bias))
        discrete = isinstance(policy.action_dist, CategoricalDistribution)
        if not discrete and head[0].shape[0] != 1:
            return None  # the speed override is one number
        return cls(tuple(extractor.extractors), layers, head, discrete)

    def __call__(self, inputs: Mapping[str, np.ndarray]) -> float:
        """The action for one (normalized) observation: the mean, or the arg max."""
        x = np.concatenate([np.asarray(inputs[k], dtype=np.float32).ravel() for k in self.keys])
        return self.forward(x)

    def forward(self, x: NDArray[np.float32]) -> float:
        """The action for the concatenated input vector (:class:`FlatInput`)."""
        for weight, bias, activation in self.layers:
            x = activation(weight @ x + bias)
        out = self.head[0] @ x + self.head[1]
        return float(np.argmax(out)) if self.discrete else float(out[0])


def _weights(parameter: Any) -> NDArray[np.float32]:
    return parameter.detach().cpu().numpy().astype(np.float32, copy=True)


class FlatInput:
    """An observation as the actor's input vector, normalized as ``VecNormalize`` does, at once.

    The keys in the actor's order, each checked for its shape, concatenated in float64;
    then ``(x - mean) / std`` clipped to the clip range on the normalized keys, the
    others passed as they are, and the float32 vector the actor takes. The same
    operations as normalizing key by key and casting (so the same bits), in a handful of
    numpy calls instead of a few per key.

    Args:
        keys: The actor's observation keys in order (:attr:`NumpyActor.keys`).
        shapes: Each key's shape in the model's observation space.
        normalized: Per normalized key: (mean, std) with ``std = sqrt(var + epsilon)``.
        clip: The clip range of normalized values.
    """

    def __init__(
        self,
        keys: tuple[str, ...],
        shapes: Mapping[str, tuple[int, ...]],
        normalized: Mapping[str, tuple[NDArray, NDArray]],
        clip: float,
    ) -> None:
        self.shapes = {key: tuple(shapes[key]) for key in keys}
        size = sum(int(np.prod(shape)) for shape in self.shapes.values())
        self._mean, self._std = np.zeros(size), np.ones(size)
        self._low, self._high = np.full(size, -np.inf), np.full(size, np.inf)
        start = 0
        for key, shape in self.shapes.items():
            end = start + int(np.prod(shape))
            if key in normalized:
                mean, std = normalized[key]
                self._mean[start:end] = np.ravel(mean)
                self._std[start:end] = np.ravel(std)
                self._low[start:end], self._high[start:end] = -clip, clip
            start = end

    def __call__(self, observation: Mapping[str, Any], name: str) -> NDArray[np.float32] | None:
        """The input vector, or None when any value is not finite.

        Raises:
            ValueError: If the observation lacks a key or has a wrong shape (``name``: the
                model, for the message).
        """
        inputs = observation_values(observation, self.shapes, f"model {name}")
        x = np.concatenate([v.astype(np.float64, copy=False).ravel() for v in inputs.values()])
        if not np.isfinite(x).all():
            return None
        scaled = (x - self._mean) / self._std
        return np.minimum(np.maximum(scaled, self._low), self._high).astype(np.float32)
