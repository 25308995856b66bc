"""Search distillation (expert iteration): the last phase of ``tapnet-train``, beyond the paper.

PPO from a Greedy-EMS warm start levels off within a quarter of an hour on RAND (validation ``C``
stays near 0.73 for the remaining half hour of a 40-minute run), while the rollout search of
:mod:`tapnet_policy.search` over the same network's top pairs packs about 0.07 more. The search is a
policy-improvement step: it plays the pair whose argmax continuation ends best. Teaching the
network's argmax to choose what the search chose, and then searching with the improved network, is
approximate policy iteration (expert iteration, Anthony et al. 2017; AlphaZero with rollouts in place
of a tree search). Every round:

1. two worker processes play ``distill_episodes`` fresh seeded instances with the current weights.
   Each decision is labelled with the search's choice (``distill_k`` candidates); half of the
   episodes then play that choice, half play the network's own argmax, so the labels also cover the
   states the argmax policy reaches on its own (DAgger, Ross et al. 2011);
2. the trainer takes gradient steps of cross-entropy towards the labels, drawn from a buffer of the
   most recent ``distill_buffer`` labelled states. The workers already play the next round with the
   weights as they were, so generation and training overlap (the labels lag one round).

Only the actor learns here; the critic is left as PPO made it.

With ``distill_opening`` D the search labels only each container's first D placements, where its
gain lies (``tools/search_gain_by_step.py``: on RAND single the search leaves the argmax at the
first placement in 13 of 30 episodes, by 0.035 C on average, and barely after the third), with more
candidates for the same cost; every other state is labelled with the network's own argmax, which
anchors the decisions it already makes well while the openings move. Measured: 20 minutes of it
(about 4200 labelled openings, ``distill_k`` 8) left validation ``C`` where it was, too.

Measured (README, *Shipped models*): on 2 shared cores, 40-64 minutes of it did not raise validation
``C`` beyond noise; the argmax came to agree with the search on only 65-75 % of states, also with
``distill_reuse`` 24 instead of the default 4.
"""
from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass

import numpy as np
import torch

from .env import EnvConfig, TapEnv
from .features import Features, collate, features, flat_actions
from .generators import generate, source_layout
from .instances import Instance
from .learned import argmax_pair
from .network import Actor, NetworkConfig, TapNetPP
from .search import in_opening, search_pair


@dataclass(frozen=True)
class Job:
    """One worker's share of a round: which episodes to play, with which weights."""

    weights: dict
    network: NetworkConfig
    kind: str
    boxes: int
    config: EnvConfig
    k: int
    seeds: list
    """One ``np.random.default_rng`` seed per episode."""
    follow_search: list
    """Per episode: play the search's choice (else the network's argmax)."""
    opening: int = 0
    """Search only while the newest container holds fewer boxes than this (0: at every decision);
    the other states are labelled with the network's argmax."""


@dataclass(frozen=True)
class Labelled:
    """What a worker returns: labelled states and the finished episodes' ``C``."""

    states: list
    """``(Features, (row, k))``: a state and the search's choice in its feature layout."""
    search_C: list
    argmax_C: list


def play(job: Job) -> Labelled:
    """Play ``job``'s episodes, labelling every decision with the search's choice (or, past a
    container's opening, the network's argmax)."""
    torch.set_num_threads(1)
    net = TapNetPP(job.network)
    net.load_state_dict(job.weights)
    net.eval()
    scorer = Actor(net)
    env = TapEnv(job.config)
    out = Labelled([], [], [])
    for seed, follow in zip(job.seeds, job.follow_search):
        sizes = generate(job.kind, job.boxes, np.random.default_rng(seed))
        env.reset(Instance(f"distill-{seed}", sizes, source_layout(sizes)))
        while not env.done:
            feats: Features = features(env)
            searched = in_opening(env, job.opening)
            own = None if searched and follow else argmax_pair(scorer, feats)  # a label or a move
            j, k = search_pair(scorer, env, job.k) if searched else own
            out.states.append((feats, (feats.row_of(j), k)))
            env.step(*((j, k) if follow else own))
        (out.search_C if follow else out.argmax_C).append(env.metrics().C)
    return out


class Distiller:
    """The workers and the buffer of one distillation phase."""

    def __init__(self, net: TapNetPP, network: NetworkConfig, args, seed_base: int):
        self.net, self.network, self.args = net, network, args
        self.seed_base = seed_base
        self.buffer: list = []
        self.pool = mp.get_context("spawn").Pool(max(1, args.num_workers))
        self.pending = None

    def _submit(self, round_: int):
        """Start round ``round_`` on the workers with the current weights."""
        a = self.args
        weights = {key: value.detach().clone() for key, value in self.net.state_dict().items()}
        episodes = np.arange(a.distill_episodes)
        jobs = [Job(weights, self.network, a.source, a.boxes, a.env_config, a.distill_k,
                    [[self.seed_base, 11, round_, int(e)] for e in chunk],
                    [bool(e % 2 == 0) for e in chunk], a.distill_opening)
                for chunk in np.array_split(episodes, max(1, a.num_workers)) if len(chunk)]
        return self.pool.map_async(play, jobs)

    def round(self, round_: int, optimizer) -> dict:
        """Collect round ``round_`` (started earlier), start the next one, and train; its stats."""
        if self.pending is None:
            self.pending = self._submit(round_)
        results = self.pending.get()
        self.pending = self._submit(round_ + 1)
        fresh = [s for r in results for s in r.states]
        self.buffer = (self.buffer + fresh)[-self.args.distill_buffer:]
        a = self.args
        steps = max(1, a.distill_reuse * len(fresh) // a.minibatch_size)
        losses, agree = [], []
        for _ in range(steps):
            idx = np.random.randint(len(self.buffer), size=min(a.minibatch_size, len(self.buffer)))
            sample = [self.buffer[i] for i in idx]
            x = collate([f for f, _ in sample])
            target = flat_actions([label for _, label in sample], x["ems"].shape[1])
            logits, _ = self.net(**x)
            loss = torch.nn.functional.cross_entropy(logits, target)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), a.max_grad_norm)
            optimizer.step()
            losses.append(loss.item())
            agree.append(float((logits.argmax(1) == target).float().mean()))
        search_C = [c for r in results for c in r.search_C]
        argmax_C = [c for r in results for c in r.argmax_C]
        return {"samples": len(fresh), "loss": float(np.mean(losses)), "agreement": float(np.mean(agree)),
                "search_C": float(np.mean(search_C)) if search_C else None,
                "argmax_C": float(np.mean(argmax_C)) if argmax_C else None}

    def close(self) -> None:
        """Let the round in flight finish (a terminated worker leaves broken pipes), then stop."""
        if self.pending is not None:
            self.pending.wait()
        self.pool.close()
        self.pool.join()


def run_phase(net: TapNetPP, network: NetworkConfig, optimizer, args, state: dict, deadline: float,
              log, checkpoint, progress) -> None:
    """Distillation rounds until ``deadline``, validating every ``eval_every`` rounds."""
    for group in optimizer.param_groups:
        group["lr"] = args.distill_learning_rate
    distiller = Distiller(net, network, args, args.seed)
    try:
        while time.time() < deadline and (args.max_distill_rounds == 0
                                          or state["distill_rounds"] < args.max_distill_rounds):
            stats = distiller.round(state["distill_rounds"], optimizer)
            state["distill_rounds"] += 1
            state["distill_samples"] += stats["samples"]
            row = {"phase": "distill", "update": state["distill_rounds"], "steps": state["distill_samples"],
                   "train_C": f"{stats['argmax_C']:.4f}" if stats["argmax_C"] is not None else "",
                   "search_C": f"{stats['search_C']:.4f}" if stats["search_C"] is not None else "",
                   "loss": stats["loss"], "agreement": stats["agreement"]}
            if state["distill_rounds"] % args.eval_every == 0:
                val = checkpoint()
                row.update({"val_C": val["C"], "val_N_t": val["N_t"], "val_delta_N_t": val["delta_N_t"]})
            log(row)
            progress(row)
    finally:
        distiller.close()
