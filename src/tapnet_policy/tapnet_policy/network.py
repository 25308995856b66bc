"""The TAP-Net++ network (paper sec. 3.2, Fig. 5): source and target encoders, pair selection, critic.

Inputs are the padded batch of :func:`tapnet_policy.features.collate` (``B`` states, ``nb`` boxes,
``Ns = 6 nb`` box states, ``M`` EMS, width ``D``):

- source encoder: an object-encoder MLP over each box's features, then self-attention among the boxes
  in which the precedence ``P_i = [P^M, P^XA, P^YA, P^ZA]`` enters as a learned per-head attention
  bias: eight relation channels between boxes ``i`` and ``i'`` (``i'`` blocks ``i`` in each of the
  four rows, and ``i`` blocks ``i'``). The relations say how the boxes depend on each other without
  fixing an order or a number of boxes, so they replace the paper's position encoding and one model
  serves any ``n``. Each packing state then joins its box's embedding with its own features (oriented
  size, accessibility, grasp axis) in an MLP: ``S (B, Ns, D)``. Attending over the ``nb`` boxes rather
  than the ``6 nb`` states costs 36 times less, which is what makes CPU training practical.
- target encoder: an MLP over the normalised EMS (with the container-age feature of multi-all), then
  self-attention among the EMS: ``T (B, M, D)``.
- cross attention (``cross_layers``, beyond the paper): the box embeddings attend to the EMS and the
  EMS to the boxes, so a box knows what space is left for it and a space which boxes could fill it.
  The paper's two encoders never meet before the dot product; a box's fit then depends only on
  the four global features and its pairs' own features. The blocks start as the identity (their
  residual branches zero), so a model fine-tuned into them starts from exactly its choices.
- pair selection: matching ``M_jk = <S_j, T_k> / sqrt(D)``, feasibility
  ``F_jk = sigmoid(<MLP(S_j), MLP(T_k)> / sqrt(D))``, logits ``M ⊙ F`` on valid pairs and ``-inf``
  elsewhere, so ``softmax`` gives invalid pairs probability exactly zero (the paper's ``⊙ V``).
  Beyond the paper, an optional rest term adds a small MLP of the pair's features to ``M``: where
  the box comes to rest (our EMS bottom is not always that), what the container holds then, how
  much of the box would touch the walls and other boxes and how much space it would seal off
  beneath it (:mod:`tapnet_policy.contact`). With ``joint_pairs`` that MLP also reads the pair's
  ``S_j`` and ``T_k``, so the score of a pair is no longer a dot product plus a term blind to which
  box and which space it joins: the same gap can be cheap for a box that nothing else fits and
  costly for one with better places to go. Measured (README, *Shipped models*): fine-tuning the
  shipped models into it, or into one cross-attention layer, did not raise validation ``C``; both
  stay off by default.
- critic: masked means of the box embeddings and of ``T`` with the global features -> MLP -> value.
  It reads the same precedence-aware embeddings as the actor.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from .features import BOX_FEATURES, EMS_FEATURES, GLOBAL_FEATURES, PAIR_FEATURES, PRECEDENCE_ROWS, \
    STATE_FEATURES

RELATIONS = 2 * PRECEDENCE_ROWS
"""Relation channels of the source attention bias (see the module docstring)."""


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes and switches of the network."""

    dim: int = 64
    """Feature width ``D`` of ``S_j`` and ``T_k``."""
    heads: int = 4
    """Attention heads of every attention layer."""
    source_layers: int = 2
    """Self-attention layers among the boxes in the source encoder."""
    target_layers: int = 1
    """Self-attention layers of the target encoder."""
    feasibility: bool = True
    """Use the feasibility branch ``F`` (the ablation turns it off: logits are ``M`` alone)."""
    precedence_attention: bool = True
    """Let the precedence bias the source attention (the ablation turns it off: the boxes attend to
    each other blind to who blocks whom, and precedence reaches the network only through the
    accessibility flags, the blocker counts and the validity mask)."""
    rest_term: bool = True
    """Add the pair-feature MLP (resting height, fill, contact, gap) to the matching score (beyond
    the paper)."""
    joint_pairs: bool = False
    """Feed that MLP ``[pair features, S_j, T_k]`` instead of the pair features alone."""
    cross_layers: int = 0
    """Cross-attention layers between the box and the EMS embeddings (0: the paper's encoders)."""


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers of ``sizes`` with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1])


class AttentionBlock(nn.Module):
    """Pre-norm transformer block: ``x + MHA(LN x, bias)``, then ``x + FF(LN x)``."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim)
        self.ff = mlp([dim, 2 * dim, dim])

    def forward(self, x: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
        """``x (B, L, D)``, ``bias (B, H or 1, L, L)`` added to the scores (``-inf`` hides a key)."""
        b, length, dim = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, length, 3, self.heads, dim // self.heads) \
            .permute(2, 0, 3, 1, 4).unbind(0)  # each (B, H, L, D/H)
        x = x + self.out(_attend(q, k, v, bias))
        return x + self.ff(self.norm2(x))


def _attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Scaled dot-product attention of ``q (B, H, L, d)`` over ``k, v (B, H, L', d)`` plus ``bias``,
    heads joined again: ``(B, L, H d)``."""
    b, heads, length, split = q.shape
    scores = q @ k.transpose(-1, -2) / math.sqrt(split) + bias
    return (scores.softmax(dim=-1) @ v).transpose(1, 2).reshape(b, length, heads * split)


class CrossBlock(nn.Module):
    """Pre-norm cross attention ``x + MHA(LN x, LN y)``, then ``x + FF(LN x)``; starts as the identity."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads = heads
        self.norm_query = nn.LayerNorm(dim)
        self.norm_context = nn.LayerNorm(dim)
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim)
        self.ff = mlp([dim, 2 * dim, dim])
        for residual in (self.out, self.ff[-1]):
            nn.init.zeros_(residual.weight)
            nn.init.zeros_(residual.bias)

    def forward(self, x: torch.Tensor, y: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        """``x (B, L, D)`` attends to ``y (B, L', D)``; ``keys (B, 1, 1, L')`` hides padding."""
        b, length, dim = x.shape
        split = dim // self.heads
        q = self.q(self.norm_query(x)).view(b, length, self.heads, split).transpose(1, 2)
        k, v = self.kv(self.norm_context(y)).view(b, y.shape[1], 2, self.heads, split) \
            .permute(2, 0, 3, 1, 4).unbind(0)  # each (B, H, L', D/H)
        x = x + self.out(_attend(q, k, v, keys))
        return x + self.ff(self.norm2(x))


def _key_mask(mask: torch.Tensor) -> torch.Tensor:
    """``(B, L) bool`` -> additive bias ``(B, 1, 1, L)``: 0 for real keys, ``-inf`` for padding."""
    return torch.zeros(mask.shape, dtype=torch.float32).masked_fill(~mask, float("-inf"))[:, None, None]


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``x (B, L, D)`` over the rows where ``mask (B, L)`` is true: ``(B, D)``."""
    w = mask.to(x.dtype)[..., None]
    return (x * w).sum(1) / w.sum(1).clamp(min=1.0)


class TapNetPP(nn.Module):
    """Actor (pair logits) and critic (value) of TAP-Net++; see the module docstring."""

    def __init__(self, config: NetworkConfig = NetworkConfig()):
        super().__init__()
        d = config.dim
        self.dim = d
        self.feasibility = config.feasibility
        self.precedence_attention = config.precedence_attention
        self.rest_term = config.rest_term
        self.joint_pairs = config.joint_pairs
        self.object_encoder = mlp([BOX_FEATURES, d, d])
        self.relation_bias = nn.ModuleList([nn.Linear(RELATIONS, config.heads, bias=False)
                                            for _ in range(config.source_layers)])
        self.source_attention = nn.ModuleList([AttentionBlock(d, config.heads)
                                               for _ in range(config.source_layers)])
        self.box_norm = nn.LayerNorm(d)
        self.state_encoder = mlp([d + STATE_FEATURES, d, d])
        self.space_encoder = mlp([EMS_FEATURES, d, d])
        self.target_attention = nn.ModuleList([AttentionBlock(d, config.heads)
                                               for _ in range(config.target_layers)])
        self.target_norm = nn.LayerNorm(d)
        self.boxes_from_spaces = nn.ModuleList([CrossBlock(d, config.heads)
                                                for _ in range(config.cross_layers)])
        self.spaces_from_boxes = nn.ModuleList([CrossBlock(d, config.heads)
                                                for _ in range(config.cross_layers)])
        self.feasibility_source = mlp([d, d, d])
        self.feasibility_target = mlp([d, d, d])
        self.rest = mlp([PAIR_FEATURES + (2 * d if config.joint_pairs else 0), 32, 1])
        self.critic = mlp([2 * d + GLOBAL_FEATURES, d, 1])

    def encode_boxes(self, boxes, box_mask, precedence):
        """Precedence-aware box embeddings ``(B, nb, D)``."""
        blocked = precedence.transpose(1, 2)  # (B, 4, nb, nb): [b, r, i, i'] = i' blocks i in row r
        relations = torch.cat([blocked, blocked.transpose(2, 3)], dim=1).permute(0, 2, 3, 1)
        keys = _key_mask(box_mask)
        x = self.object_encoder(boxes)
        for to_bias, block in zip(self.relation_bias, self.source_attention):
            if self.precedence_attention:
                x = block(x, to_bias(relations).permute(0, 3, 1, 2) + keys)
            else:
                x = block(x, keys)
        return self.box_norm(x)

    def encode(self, boxes, box_mask, precedence, states, box_index, ems, ems_mask):
        """Box embeddings ``(B, nb, D)``, source features ``S (B, Ns, D)``, target ``T (B, M, D)``."""
        x = self.encode_boxes(boxes, box_mask, precedence)
        t = self.space_encoder(ems)
        ems_keys = _key_mask(ems_mask)
        for block in self.target_attention:
            t = block(t, ems_keys)
        t = self.target_norm(t)
        box_keys = _key_mask(box_mask)
        for to_boxes, to_spaces in zip(self.boxes_from_spaces, self.spaces_from_boxes):
            x, t = to_boxes(x, t, ems_keys), to_spaces(t, x, box_keys)
        of_state = x.gather(1, box_index[..., None].expand(-1, -1, self.dim))
        s = self.state_encoder(torch.cat([of_state, states], dim=-1))
        return x, s, t

    def pair_logits(self, s, t, valid, pairs):
        """Logits ``(B, Ns, M)``: ``M ⊙ F`` on valid pairs, ``-inf`` on the others."""
        scale = 1.0 / math.sqrt(self.dim)
        score = s @ t.transpose(1, 2) * scale
        if self.rest_term:
            # Only a few percent of the pairs are valid: run the pair MLP on those alone.
            rest = torch.zeros_like(score)
            inputs = pairs[valid]
            if self.joint_pairs:
                at = valid.nonzero()  # (P, 3): batch, state row, EMS, in the order of pairs[valid]
                inputs = torch.cat([inputs, s[at[:, 0], at[:, 1]], t[at[:, 0], at[:, 2]]], dim=-1)
            rest[valid] = self.rest(inputs).squeeze(-1)
            score = score + rest
        if self.feasibility:
            score = score * torch.sigmoid(self.feasibility_source(s) @
                                          self.feasibility_target(t).transpose(1, 2) * scale)
        return score.masked_fill(~valid, float("-inf"))

    def value(self, x, t, box_mask, ems_mask, global_):
        """Critic ``(B,)``: expected compactness still to come."""
        pooled = torch.cat([_masked_mean(x, box_mask), _masked_mean(t, ems_mask), global_], dim=1)
        return self.critic(pooled).squeeze(-1)

    def forward(self, boxes, box_mask, precedence, states, box_index, ems, ems_mask, valid, pairs,
                global_):
        """Flat logits ``(B, Ns * M)`` (index ``row * M + k``) and value ``(B,)``.

        Padding states need no mask: they have no valid pair, and nothing attends to them.
        """
        x, s, t = self.encode(boxes, box_mask, precedence, states, box_index, ems, ems_mask)
        logits = self.pair_logits(s, t, valid, pairs)
        return logits.flatten(1), self.value(x, t, box_mask, ems_mask, global_)


class Actor(nn.Module):
    """The actor alone, for export: the same inputs, flat logits ``(B, Ns * M)`` out."""

    def __init__(self, net: TapNetPP):
        super().__init__()
        self.net = net

    def forward(self, boxes, box_mask, precedence, states, box_index, ems, ems_mask, valid, pairs,
                global_):
        _, s, t = self.net.encode(boxes, box_mask, precedence, states, box_index, ems, ems_mask)
        return self.net.pair_logits(s, t, valid, pairs).flatten(1)
