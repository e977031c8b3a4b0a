"""A vectorized masked MultiCategorical: sb3-contrib's distribution in a few tensor ops.

sb3-contrib's :class:`MaskableMultiCategoricalDistribution` builds one torch ``Categorical``
per head, twice (before and after masking, each with argument validation), and masks,
normalizes, takes log-probabilities and entropies head by head. With MAPPO's three small heads
(e.g. ``[8, 4, 9]``) these per-head Python and tiny-kernel costs, forward and backward, were a
large share of a PPO update (``docs/PERFORMANCE.md``). This subclass computes the
same quantities on all heads at once, on the logits padded to ``(batch, heads, max size)``.
"""

from __future__ import annotations

import torch as th
from sb3_contrib.common.maskable.distributions import (
    MaskableCategorical,
    MaskableMultiCategoricalDistribution,
    MaybeMasks,
)

__all__ = ["VectorizedMaskableMultiCategoricalDistribution"]

_MASKED = -1e8
"""sb3-contrib's logit of a masked-out value (``HUGE_NEG``)."""
_PADDED = -2e8
"""Logit of a padding slot: below a masked value so a head whose values are all masked out is
uniform over its own values, as in sb3-contrib, and never over the padding."""


class VectorizedMaskableMultiCategoricalDistribution(MaskableMultiCategoricalDistribution):
    """:class:`MaskableMultiCategoricalDistribution` on all heads at once.

    Per head ``h`` with logits ``x_h`` and mask ``m_h``, as sb3-contrib: masked-out logits
    set to ``-1e8``, ``log p_h = log_softmax``; ``log_prob`` sums the heads' log-probabilities
    of the actions, ``entropy`` sums ``-sum(p log p)`` over each head's allowed values, ``mode``
    is each head's argmax of ``p``, ``sample`` draws each head from ``p``. Departures, none
    changing a value beyond float rounding:

    1. log-softmax once, of the masked logits (sb3-contrib's ``Categorical`` normalizes the
       raw logits, masks them and normalizes again: the same probabilities);
    2. no torch argument validation (sb3-contrib's ``Categorical`` checks the logits' and the
       actions' support at every call);
    3. the padding slots (logit ``-2e8``, probability exactly 0) add nothing to the sums.

    ``sample`` draws head by head on views of the padded probabilities, with the same
    ``torch.multinomial`` calls as sb3-contrib, so the random stream is unchanged.
    :attr:`distributions` builds sb3-contrib's per-head ``MaskableCategorical`` on demand
    (for inspection and tests; training does not use it).
    """

    def __init__(self, action_dims: list[int]) -> None:
        super().__init__(action_dims)
        dims = [int(d) for d in action_dims]
        self._dims, k = dims, max(dims)
        offsets = [sum(dims[:h]) for h in range(len(dims))]
        # (heads, k): the column of the flat logits each padded slot reads (0 for padding).
        valid = th.tensor([[j < d for j in range(k)] for d in dims])
        self._valid = valid
        self._index = th.tensor(
            [[o + j if j < d else 0 for j in range(k)] for o, d in zip(offsets, dims, strict=True)]
        ).flatten()
        self._fill = th.where(valid, _MASKED, _PADDED)  # float32 (heads, k)
        self._on: dict[th.device, tuple[th.Tensor, th.Tensor, th.Tensor]] = {}
        self._logits: th.Tensor | None = None  # raw (batch, sum(dims))
        self._masks: th.Tensor | None = None  # bool (batch, sum(dims)) or None
        self._allowed_p: th.Tensor | None = None  # cached bool (batch, heads, k)
        self._log_p: th.Tensor | None = None  # cached (batch, heads, k)

    # ------------------------------------------------------------------ parameters and masks

    def proba_distribution(
        self, action_logits: th.Tensor
    ) -> VectorizedMaskableMultiCategoricalDistribution:
        # Departure from the parent: store the logits; no per-head Categorical.
        self._logits = action_logits.view(-1, sum(self._dims))
        self._masks, self._allowed_p, self._log_p = None, None, None
        return self

    def apply_masking(self, masks: MaybeMasks) -> None:
        assert self._logits is not None, "Must set distribution parameters"
        if masks is None:
            self._masks = None
        else:
            device = self._logits.device
            self._masks = th.as_tensor(masks, dtype=th.bool, device=device).view(
                -1, sum(self._dims)
            )
        self._allowed_p, self._log_p = None, None

    def _constants(self, device: th.device) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """(index, valid, fill) on ``device``, copied there once."""
        if device not in self._on:
            self._on[device] = (
                self._index.to(device),
                self._valid.to(device),
                self._fill.to(device),
            )
        return self._on[device]

    def _padded(self, x: th.Tensor) -> th.Tensor:
        """(batch, sum(dims)) -> (batch, heads, k), each head's columns, padded."""
        index = self._constants(x.device)[0]
        return x.index_select(1, index).view(x.shape[0], len(self._dims), -1)

    def _allowed(self) -> th.Tensor:
        """bool (batch, heads, k): allowed values (all of a head's values without masks)."""
        assert self._logits is not None
        if self._allowed_p is None:
            valid = self._constants(self._logits.device)[1]
            if self._masks is None:
                self._allowed_p = valid.expand(self._logits.shape[0], *valid.shape)
            else:
                self._allowed_p = self._padded(self._masks) & valid
        return self._allowed_p

    def log_probs(self) -> th.Tensor:
        """(batch, heads, k) log-probabilities of every value of every head."""
        assert self._logits is not None, "Must set distribution parameters"
        if self._log_p is None:
            x = self._logits
            fill = self._constants(x.device)[2].to(x.dtype)
            masked = th.where(self._allowed(), self._padded(x), fill)
            self._log_p = th.log_softmax(masked, dim=-1)
        return self._log_p

    # ------------------------------------------------------------------ distribution

    def head_log_probs(self, actions: th.Tensor) -> th.Tensor:
        """(batch, heads) log-probability of each head's value of ``actions``."""
        log_p = self.log_probs()
        heads, k = log_p.shape[1:]
        actions = actions.view(-1, heads).long()
        index = actions + th.arange(heads, device=actions.device) * k
        return log_p.reshape(-1, heads * k).gather(1, index)

    def log_prob(self, actions: th.Tensor) -> th.Tensor:
        return self.head_log_probs(actions).sum(dim=1)

    def entropy(self) -> th.Tensor:
        log_p = self.log_probs()
        p_log_p = th.where(self._allowed(), log_p * log_p.exp(), 0.0)
        return (-p_log_p.sum(-1)).sum(dim=1)

    def sample(self) -> th.Tensor:
        probs = self.log_probs().exp()
        return th.stack(
            [
                th.multinomial(probs[:, h, :d], 1, True).squeeze(-1)
                for h, d in enumerate(self._dims)
            ],
            dim=1,
        )

    def mode(self) -> th.Tensor:
        return th.argmax(self.log_probs().exp(), dim=-1)

    @property
    def distributions(self) -> list[MaskableCategorical]:
        """sb3-contrib's per-head masked categoricals of the current logits and masks."""
        if self._logits is None:
            return []
        heads = [MaskableCategorical(logits=x) for x in th.split(self._logits, self._dims, 1)]
        if self._masks is not None:
            for head, m in zip(heads, th.split(self._masks, self._dims, 1), strict=True):
                head.apply_masking(m)
        return heads

    @distributions.setter
    def distributions(self, value: list[MaskableCategorical]) -> None:
        """The parent's ``__init__`` sets an empty list; nothing to keep."""
