"""Model sizes, torch-free: presets and run metadata read them without building a network."""

from __future__ import annotations

from dataclasses import dataclass

ONEHOT_DIM = 8
"""Smallest size of the one-hot embedding (room for 8 trained robots, as the authors); a
generalist trained on more robots gets one slot per robot (``onehot_size``)."""

PHYSICAL_DIM = 16
"""Size of the physical embedding."""


@dataclass(frozen=True)
class WorldModelCfg:
    """Sizes of the world model and policy."""

    image_height: int = 64
    image_width: int = 96
    channels: tuple[int, int, int, int] = (32, 48, 64, 96)
    embed_dim: int = 256
    speed_dim: int = 32
    deter_dim: int = 256
    stoch_dim: int = 32
    action_embed_dim: int = 32
    route_layers: int = 3
    route_hidden: int = 64
    policy_dim: int = 256
    attn_heads: int = 4
    path_points: int = 5
    action_scale: tuple[float, float, float] = (2.0, 1.0, 1.5)
    """Command head output scale: tanh * scale = (vx m/s, vy m/s, wz rad/s)."""
    path_scale: float = 3.0
    speed_scale: float = 1.5
    decoder_channels: int = 32

    def __post_init__(self) -> None:
        if self.image_height % 16 or self.image_width % 16:
            raise ValueError("image_height and image_width must be multiples of 16")

    @property
    def latent_dim(self) -> int:
        """Size of [h, z]."""
        return self.deter_dim + self.stoch_dim


CONDITIONS = ("input", "every")
"""Where a generalist's embedding enters its network (``GeneralistCfg.condition``)."""


def check_condition(condition: str) -> None:
    """Refuse a ``condition`` that is not one of ``CONDITIONS``, naming the field."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition must be one of {', '.join(CONDITIONS)}, got '{condition}'")


@dataclass(frozen=True)
class GeneralistCfg:
    """Generalist network sizes."""

    input_dim: int
    embedding: str = "physical"
    hidden: tuple[int, ...] = (512, 256, 128)
    init_std: float = 0.1
    trained: int = 0
    """How many robots it is trained on (sizes the one-hot embedding)."""
    condition: str = "input"
    """Where e enters: ``input`` (beside p_hat, the first layer only, as the paper) or
    ``every`` (beside each hidden layer's input and the output layer's too)."""

    def __post_init__(self) -> None:
        check_condition(self.condition)

    @property
    def embedding_dim(self) -> int:
        """Size of e."""
        return PHYSICAL_DIM if self.embedding == "physical" else onehot_size(self.trained)


def onehot_size(trained: int) -> int:
    """Slots of the one-hot embedding for ``trained`` robots: 8, or one per robot beyond 8."""
    return max(ONEHOT_DIM, trained)
