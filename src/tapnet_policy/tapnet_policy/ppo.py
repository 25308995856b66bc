"""``tapnet-train``: PPO training of TAP-Net++ (paper sec. 3.2, "Network training"), CleanRL style.

The action space is the valid (box state, EMS) pairs only (invalid pairs have probability zero). The
reward is the paper's final compactness ``C``, handed out as the exactly equivalent telescoping
``C_t - C_{t-1}`` (see :mod:`tapnet_policy.env_pool`) with ``gamma = 1``; ``--reward fill-squared``
rewards the mean squared container fill instead, which the multi settings' ``C`` (a step function of
``N_t`` once every box is packed) cannot rank. Every episode packs a fresh
random instance; a fixed seeded validation set is packed with argmax decoding every ``eval_every``
updates, and the model with the best validation ``C`` is kept as ``best.pt``.

Optionally the run starts by behaviour cloning a heuristic (``bc_teacher``, e.g. Greedy EMS or
Max-contact) for ``bc_minutes`` (cross-entropy on its choices), which gives PPO a policy at the
heuristic's level to improve on.

Writes into ``run_dir``: ``checkpoint.pt`` (for ``--resume``), ``best.pt``, ``log.csv``, ``curve.png``;
with ``--export`` the best actor as TorchScript plus its entry in the folder's ``manifest.json``.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import shlex
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from tqdm import tqdm

from .baselines import HEURISTICS
from .bench import run_benchmark
from .container import PACKING_CORNERS
from .env import EnvConfig
from . import expert_iteration
from .env_pool import REWARDS, EnvPool
from .export import export_actor
from .features import ACTIONS, collate, flat_actions, to_pairs
from .group_advantage import group_rollout
from .instances import make_instances
from .learned import NetworkPolicy
from .network import Actor, NetworkConfig, TapNetPP
from .policy_io import ModelFileError, exported_weights
from .settings import Target


ADVANTAGES = ("gae", "group")
"""How PPO estimates advantages (:attr:`Args.advantage`)."""


@dataclass(frozen=True)
class Args:
    """Every setting of a training run."""

    setting: str = "rand-single"
    """Source kind and target setting, ``KIND-TARGET``: e.g. ``rand-single``, ``rand-multi-last``."""
    boxes: int = 20
    """Boxes per training and validation instance."""
    seed: int = 1
    """Seed of the network initialisation, sampling and training instances."""
    minutes: float = 45.0
    """Wall-clock budget of the whole run (behaviour cloning included), minutes."""
    max_updates: int = 0
    """Stop after this many PPO updates as well (0: only the time budget counts)."""
    num_envs: int = 32
    """Environments stepped in parallel."""
    num_workers: int = 2
    """Worker processes stepping the environments (0: all in the trainer's process)."""
    rollout_steps: int = 16
    """Steps per environment per update with ``--advantage gae``; the batch is
    ``num_envs * rollout_steps`` transitions."""
    reward: str = "compactness"
    """The final potential the return equals (:data:`tapnet_policy.env_pool.REWARDS`): ``compactness``,
    the paper's ``C``, or ``fill-squared``, the mean squared container fill. Validation and the best
    model are judged by ``C`` either way."""
    gamma: float = 1.0
    """Discount; 1 keeps the return equal to the final potential."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    advantage: str = "gae"
    """``gae``: the critic's GAE over ``rollout_steps`` steps of every environment; ``group``: every
    update packs one sampled episode per environment, ``group_size`` environments to an instance,
    and an episode's advantage is its ``C`` against the rest of its group
    (:mod:`tapnet_policy.group_advantage`)."""
    group_size: int = 8
    """Environments packing the same instance with ``--advantage group``; divides ``num_envs``."""
    learning_rate: float = 3e-4
    """Adam step size (PPO and behaviour cloning); a resume takes the one it is given."""
    anneal_lr: bool = False
    """Decay the PPO step size linearly to zero at the end of the PPO budget, from
    ``learning_rate`` at the run's start (behaviour cloning's minutes count, so PPO starts a little
    below it; CleanRL's ``anneal_lr``): late updates then refine the policy instead of moving it about
    the plateau by a full step. The budget is the time or, with ``max_updates``, whichever of the two
    has less of itself left."""
    weight_average: float = 0.0
    """Validate, keep and export an exponential moving average of the weights, this decay per PPO
    update (0: the weights themselves; :func:`torch.optim.swa_utils.get_ema_multi_avg_fn`). PPO keeps
    stepping the raw weights, which wander about the plateau by a step each update; their average over
    the last ``1 / (1 - decay)`` updates should sit nearer its middle (Polyak averaging, as SWA does for
    supervised nets; fine-tuning RAND single it packed no more, README *Shipped models*). The average
    starts at the weights of the first PPO update."""
    update_epochs: int = 4
    """Passes over each batch."""
    minibatch_size: int = 128
    """Transitions per gradient step."""
    clip_coef: float = 0.2
    """PPO ratio clip."""
    ent_coef: float = 0.01
    """Entropy bonus weight."""
    vf_coef: float = 0.5
    """Value loss weight."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    bc_minutes: float = 0.0
    """Behaviour cloning of ``bc_teacher`` before PPO, minutes (0: none)."""
    bc_teacher: str = "greedy-ems"
    """The heuristic behaviour cloning imitates, e.g. ``greedy-ems`` or ``max-contact``
    (:data:`tapnet_policy.baselines.HEURISTICS`; the TAP-Net baseline can only imitate Greedy EMS,
    whose placement rule it is bound to)."""
    distill_minutes: float = 0.0
    """Search distillation after PPO, minutes, out of ``minutes`` (0: none; see
    :mod:`tapnet_policy.expert_iteration`)."""
    distill_k: int = 4
    """Candidates of the rollout search that labels the distillation states."""
    distill_opening: int = 0
    """Search-label only each container's first this many placements, the rest with the network's
    own argmax (0: search at every decision; :mod:`tapnet_policy.expert_iteration`)."""
    distill_episodes: int = 32
    """Episodes played per distillation round."""
    distill_buffer: int = 20000
    """Most recent labelled states kept for the distillation's gradient steps."""
    distill_reuse: int = 4
    """Gradient steps per round = ``distill_reuse`` x new states / ``minibatch_size``."""
    distill_learning_rate: float = 1e-4
    """Adam step size of the distillation."""
    max_distill_rounds: int = 0
    """Stop the distillation after this many rounds as well (0: only the time budget counts)."""
    eval_every: int = 20
    """Validate (argmax) and checkpoint every this many updates."""
    eval_instances: int = 50
    """Validation instances, ``make_instances(kind, eval_instances, boxes, eval_seed)``."""
    eval_seed: int = 1000
    """Seed of the validation set (the benchmark uses seed 0)."""
    dim: int = 64
    """Network width ``D``."""
    heads: int = 4
    """Attention heads."""
    feasibility: bool = True
    """Use the feasibility branch (off: the ablation)."""
    precedence_attention: bool = True
    """Let the precedence bias the source attention (off: the precedence-encoder ablation)."""
    joint_pairs: bool = False
    """Let the pair MLP read each pair's ``S_j`` and ``T_k`` too (:class:`NetworkConfig`)."""
    cross_layers: int = 0
    """Cross-attention layers between boxes and EMS (:class:`NetworkConfig`); a model fine-tuned
    (``--init-from``) into more of them than it has starts from exactly its choices."""
    constrained_ems: bool = True
    """Offer the paper's constrained EMS besides the original ones (off: the ablation)."""
    packing_corners: int = 1
    """Bottom corners of an EMS a box may be packed into, 1 (DBL) or 4 (the packing-corner ablation,
    :class:`tapnet_policy.env.EnvConfig`)."""
    observation: str = "full"
    """Which source boxes the network reads, ``full`` or ``seen`` (only those a camera above the
    source sees, as in the cell; :class:`tapnet_policy.env.EnvConfig`). Validation uses it too."""
    action: str = "pair"
    """``pair``: TAP-Net++; ``state``: the TAP-Net baseline, which chooses the box state and places
    it by the Greedy EMS rule (:data:`tapnet_policy.features.ACTIONS`)."""
    run_dir: str = "runs/rand-single"
    """Folder of the checkpoints, log and curve."""
    init_from: str = ""
    """Start from this exported model (e.g. a shipped ``models/*.pt``) instead of a fresh network:
    fine-tuning a model to a new setting. The manifest records it."""
    resume: bool = False
    """Continue from ``run_dir/checkpoint.pt`` until the total budget is spent."""
    export: str = ""
    """After training, export the best actor to this ``.pt`` path and add it to the manifest."""

    def __post_init__(self):
        if self.reward not in REWARDS:
            raise ValueError(f"--reward {self.reward!r} is not one of {sorted(REWARDS)}")
        if self.advantage not in ADVANTAGES:
            raise ValueError(f"--advantage {self.advantage!r} is not one of {ADVANTAGES}")
        if self.advantage == "group" and (self.group_size < 2 or self.num_envs % self.group_size):
            raise ValueError(f"--group-size {self.group_size} must be at least 2 and divide "
                             f"--num-envs {self.num_envs}")
        if self.action not in ACTIONS:
            raise ValueError(f"--action {self.action!r} is not one of {ACTIONS}")
        if self.bc_teacher not in HEURISTICS:
            raise ValueError(f"--bc-teacher {self.bc_teacher!r} is not one of {sorted(HEURISTICS)}")
        if self.action == "state" and self.bc_teacher != "greedy-ems":
            raise ValueError("the TAP-Net baseline places by the Greedy EMS rule: it can only clone greedy-ems")
        if self.action == "state" and self.distill_minutes > 0:
            raise ValueError("search distillation ranks (box state, EMS) pairs; it needs --action pair")
        if self.packing_corners not in PACKING_CORNERS:
            raise ValueError(f"--packing-corners {self.packing_corners} is not one of {PACKING_CORNERS}")
        if not 0 <= self.weight_average < 1:
            raise ValueError(f"--weight-average {self.weight_average} must be in [0, 1)")
        if not 0 <= self.distill_minutes < self.minutes:
            raise ValueError(f"--distill-minutes {self.distill_minutes} must be in [0, --minutes)")

    @property
    def source(self) -> str:
        return self.setting.split("-", 1)[0]

    @property
    def target(self) -> Target:
        return Target(self.setting.split("-", 1)[1])

    @property
    def env_config(self) -> EnvConfig:
        return EnvConfig(target=self.target, constrained_ems=self.constrained_ems,
                         packing_corners=self.packing_corners, observation=self.observation)


LOG_FIELDS = ["phase", "update", "steps", "minutes", "train_C", "loss", "value_loss", "entropy",
              "approx_kl", "clip_fraction", "val_C", "val_N_t", "val_delta_N_t", "search_C", "agreement",
              "learning_rate"]
"""Columns of ``log.csv``; a distillation row's ``train_C`` is of the episodes played by argmax."""


def parse_args(argv=None) -> Args:
    """``Args`` from the command line: one ``--field-name`` per field."""
    p = argparse.ArgumentParser(prog="tapnet-train", description=__doc__.split("\n")[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type == "bool":
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            p.add_argument(flag, type=type(f.default), default=f.default)
    return Args(**vars(p.parse_args(argv)))


def validate(net: TapNetPP, args: Args, instances) -> dict:
    """Argmax benchmark summary (``C``, ``N_t``, ``delta_N_t`` means) on the validation set."""
    net.eval()
    doc = run_benchmark(instances, NetworkPolicy(Actor(net), "val", args.action), args.env_config,
                        progress=False)
    net.train()
    return {key: doc["summary"][key]["mean"] for key in ("C", "N_t", "delta_N_t")}


def minibatches(size: int, args: Args):
    """Index arrays of ``update_epochs`` shuffled passes over ``size`` transitions."""
    for _ in range(args.update_epochs):
        order = np.random.permutation(size)
        for start in range(0, size, args.minibatch_size):
            yield order[start:start + args.minibatch_size]


def behaviour_clone(net, optimizer, pool: EnvPool, args: Args, deadline: float, log) -> None:
    """Cross-entropy on the teacher's choices, on batches of its own trajectories, until ``deadline``."""
    feats = pool.reset()
    rounds = 0
    while time.time() < deadline and (args.max_updates == 0 or rounds < args.max_updates):
        batch, choices = [], []
        for _ in range(args.rollout_steps):
            expert = pool.expert_actions()
            batch += feats
            choices += [(f.row_of(j), k) for f, (j, k) in zip(feats, expert)]
            feats = [t.features for t in pool.step(expert)]
        for idx in minibatches(len(batch), args):
            x = collate([batch[i] for i in idx])
            logits, _ = net(**x)
            loss = torch.nn.functional.cross_entropy(
                logits, flat_actions([choices[i] for i in idx], x["ems"].shape[1]))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        rounds += 1
        log({"phase": "bc", "update": rounds, "loss": loss.item()})


def ppo_update(net, optimizer, batch, rows_k, logprobs, advantages, returns, args: Args) -> dict:
    """``update_epochs`` passes of clipped-objective minibatch steps; the last minibatch's stats."""
    for idx in minibatches(len(batch), args):
        x = collate([batch[i] for i in idx])
        logits, value = net(**x)
        dist = torch.distributions.Categorical(logits=logits)
        new_logprob = dist.log_prob(flat_actions([rows_k[i] for i in idx], x["ems"].shape[1]))
        log_ratio = new_logprob - logprobs[idx]
        ratio = log_ratio.exp()
        adv = advantages[idx]
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        policy_loss = torch.max(-adv * ratio,
                                -adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
        value_loss = 0.5 * ((value - returns[idx]) ** 2).mean()
        # Entropy over valid pairs only: p log p is 0 where p is 0, which Categorical gets as nan.
        p = logits.softmax(-1)
        entropy = -(p * logits.log_softmax(-1).nan_to_num(neginf=0.0)).sum(-1).mean()
        loss = policy_loss - args.ent_coef * entropy + args.vf_coef * value_loss
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), args.max_grad_norm)
        optimizer.step()
    with torch.no_grad():
        approx_kl = float(((ratio - 1) - log_ratio).mean())
        clip_fraction = float(((ratio - 1).abs() > args.clip_coef).float().mean())
    return {"loss": loss.item(), "value_loss": value_loss.item(), "entropy": entropy.item(),
            "approx_kl": approx_kl, "clip_fraction": clip_fraction}


def gae(rewards, values, dones, last_value, gamma, lam):
    """Advantages and returns ``(T, E)`` from rewards, values, dones ``(T, E)`` and ``last_value (E,)``.

    ``dones[t]`` says step ``t`` ended its episode, so ``values[t + 1]`` belongs to a new one.
    """
    steps = len(rewards)
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(last_value)
    for t in reversed(range(steps)):
        next_value = last_value if t == steps - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
    return advantages, advantages + values


def gae_rollout(net, pool: EnvPool, feats: list, args: Args) -> dict:
    """``rollout_steps`` sampled steps of every environment from ``feats``, with GAE advantages.

    Returns the transitions flattened over steps and environments (``batch``, ``rows_k``,
    ``logprobs``, ``advantages``, ``returns``), the ``C`` of the episodes that ended (``finals``) and
    the states to continue from (``next_features``).
    """
    batch, rows_k, logprobs, values, rewards, dones, finals = [], [], [], [], [], [], []
    for _ in range(args.rollout_steps):
        with torch.no_grad():
            logits, value = net(**collate(feats))
        dist = torch.distributions.Categorical(logits=logits)  # -inf pairs are never drawn
        flat = dist.sample()
        logprobs.append(dist.log_prob(flat))
        step_rows_k, env_actions = to_pairs(flat, feats)
        batch += feats
        rows_k += step_rows_k
        values.append(value)
        transitions = pool.step(env_actions)
        feats = [t.features for t in transitions]
        rewards.append(torch.tensor([t.reward for t in transitions], dtype=torch.float32))
        dones.append(torch.tensor([float(t.done) for t in transitions]))
        finals += [t.final[0] for t in transitions if t.final]
    with torch.no_grad():
        _, last_value = net(**collate(feats))
    advantages, returns = gae(torch.stack(rewards), torch.stack(values), torch.stack(dones),
                              last_value, args.gamma, args.gae_lambda)
    return {"batch": batch, "rows_k": rows_k, "logprobs": torch.cat(logprobs),
            "advantages": advantages.flatten(), "returns": returns.flatten(), "finals": finals,
            "next_features": feats}


CURVES = (("ppo", "train_C", "PPO episodes (sampled)"),
          ("distill", "train_C", "distillation episodes (argmax)"),
          ("distill", "search_C", "distillation episodes (search)"),
          (None, "val_C", "validation (argmax)"))
"""What the training curve draws: ``(phase or None for all, column, label)``."""


def plot_curve(csv_path: str, png_path: str) -> None:
    """Training ``C`` of each phase's episodes and validation ``C`` against minutes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with open(csv_path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["phase"] != "bc"]
    fig, ax = plt.subplots(figsize=(6, 4))
    for phase, key, label in CURVES:
        points = [(float(r["minutes"]), float(r[key])) for r in rows
                  if r.get(key) and phase in (None, r["phase"])]
        if points:
            ax.plot(*zip(*points), label=label, marker="." if key == "val_C" else None,
                    lw=1.5 if key == "val_C" else 0.8)
    ax.set_xlabel("minutes")
    ax.set_ylabel("compactness C")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)


def logged_until(csv_path: str, state: dict) -> list[dict]:
    """The log rows up to the checkpoint ``state``: what a run logged after its last checkpoint
    (it stopped or crashed before the next) is not part of the history a resume continues."""
    last = {"bc": float("inf"), "ppo": state["update"], "distill": state["distill_rounds"]}
    with open(csv_path, newline="") as f:
        return [r for r in csv.DictReader(f) if int(r["update"]) <= last[r["phase"]]]


def load_widened(net: TapNetPP, weights: dict, path: str) -> None:
    """Load an exported model's ``weights`` into ``net``, which may have cross-attention blocks the
    model lacks (they start as the identity); any other difference is an error naming ``path``."""
    result = net.load_state_dict(weights, strict=False)
    new = [k for k in result.missing_keys if not k.startswith(("boxes_from_spaces.", "spaces_from_boxes."))]
    if new or result.unexpected_keys:
        raise ModelFileError(f"{path}: its network differs from the one to fine-tune beyond the "
                             f"cross-attention blocks (missing {new[:3]}, unexpected "
                             f"{result.unexpected_keys[:3]})")


def train(args: Args, argv: list[str] | None = None) -> dict:
    """Run the training that ``args`` (parsed from ``argv``, default ``sys.argv``) describes; returns
    the best validation summary. The manifest entry lists the commands of the run and its resumes."""
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    os.makedirs(args.run_dir, exist_ok=True)
    paths = {name: os.path.join(args.run_dir, name) for name in
             ("checkpoint.pt", "best.pt", "log.csv", "curve.png")}
    network = NetworkConfig(dim=args.dim, heads=args.heads, feasibility=args.feasibility,
                            precedence_attention=args.precedence_attention, joint_pairs=args.joint_pairs,
                            cross_layers=args.cross_layers)
    net = TapNetPP(network)
    optimizer = torch.optim.Adam(net.parameters(), lr=args.learning_rate, eps=1e-5)
    average = (AveragedModel(net, multi_avg_fn=get_ema_multi_avg_fn(args.weight_average))
               if args.weight_average else None)
    state = {"update": 0, "steps": 0, "minutes": 0.0, "best": None, "bc_done": False,
             "distill_rounds": 0, "distill_samples": 0, "commands": []}
    if args.init_from and not args.resume:
        load_widened(net, exported_weights(args.init_from, net.rest[0].in_features), args.init_from)
    if args.resume:
        ckpt = torch.load(paths["checkpoint.pt"], weights_only=False)
        net.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        if average is not None and ckpt.get("average") is not None:
            average.load_state_dict(ckpt["average"])
        for group in optimizer.param_groups:  # the saved state holds the old run's step size
            group["lr"] = args.learning_rate
        state.update(ckpt["state"])
    state["commands"] = state["commands"] + [
        "tapnet-train " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))]
    start = time.time() - 60 * state["minutes"]
    deadline = start + 60 * args.minutes
    ppo_deadline = deadline - 60 * args.distill_minutes
    kept = logged_until(paths["log.csv"], state) if args.resume else []
    log_file = open(paths["log.csv"], "w", newline="")
    writer = csv.DictWriter(log_file, LOG_FIELDS)
    writer.writeheader()
    writer.writerows(kept)
    log_file.flush()  # a crash before the first new row must not lose the history

    def log(row):
        writer.writerow({"minutes": f"{(time.time() - start) / 60:.3f}", **row})
        log_file.flush()

    def checkpoint() -> dict:
        """Validate the weights (or their average, once it has one), keep them if they are the best so
        far, save the checkpoint; the summary."""
        judged = average.module if average is not None and average.n_averaged > 0 else net
        val = validate(judged, args, val_set)
        if state["best"] is None or val["C"] > state["best"]["C"]:
            state["best"] = {**val, "update": state["update"], "distill_round": state["distill_rounds"]}
            torch.save(judged.state_dict(), paths["best.pt"])
        state["minutes"] = (time.time() - start) / 60
        torch.save({"model": net.state_dict(), "optimizer": optimizer.state_dict(), "state": state,
                    "average": None if average is None else average.state_dict(),
                    "args": dataclasses.asdict(args)}, paths["checkpoint.pt"])
        return val

    val_set = make_instances(args.source, args.eval_instances, args.boxes, args.eval_seed)
    pool = EnvPool(args.source, args.boxes, args.env_config, args.num_envs,
                   args.num_workers, args.seed, args.action, args.bc_teacher, args.reward)
    try:
        if args.bc_minutes > 0 and not state["bc_done"]:
            behaviour_clone(net, optimizer, pool, args, min(deadline, start + 60 * args.bc_minutes), log)
            state["bc_done"] = True
        feats = pool.reset() if args.advantage == "gae" else None  # group rollouts reset per update
        progress = tqdm(total=int(60 * args.minutes), initial=int(time.time() - start), unit="s",
                        desc=f"ppo {args.setting}")
        while (time.time() < ppo_deadline and state["distill_rounds"] == 0
               and (args.max_updates == 0 or state["update"] < args.max_updates)):
            if args.advantage == "group":
                r = group_rollout(net, pool, args.num_envs, args.group_size, args.seed, state["update"])
                finals = [f[0] for f in r["finals"]]
            else:
                r = gae_rollout(net, pool, feats, args)
                feats, finals = r["next_features"], r["finals"]
            if args.anneal_lr:
                left = max(0.0, ppo_deadline - time.time()) / (ppo_deadline - start)
                if args.max_updates:
                    left = min(left, 1 - state["update"] / args.max_updates)
                for group in optimizer.param_groups:
                    group["lr"] = args.learning_rate * left
            stats = ppo_update(net, optimizer, r["batch"], r["rows_k"], r["logprobs"], r["advantages"],
                               r["returns"], args)
            if average is not None:
                average.update_parameters(net)
            state["update"] += 1
            state["steps"] += len(r["batch"])
            row = {"phase": "ppo", "update": state["update"], "steps": state["steps"],
                   "train_C": f"{np.mean(finals):.4f}" if finals else "",
                   "learning_rate": f"{optimizer.param_groups[0]['lr']:.3g}", **stats}
            if state["update"] % args.eval_every == 0:
                val = checkpoint()
                row.update({"val_C": val["C"], "val_N_t": val["N_t"], "val_delta_N_t": val["delta_N_t"]})
            log(row)
            progress.update(int(time.time() - start) - progress.n)
            progress.set_postfix(C=row["train_C"], val=(state["best"] or {}).get("C"))
        if args.distill_minutes > 0:
            progress.set_description(f"distill {args.setting}")

            def show(row):
                progress.update(int(time.time() - start) - progress.n)
                progress.set_postfix(C=row["train_C"], search=row["search_C"],
                                     val=(state["best"] or {}).get("C"))
            expert_iteration.run_phase(net, network, optimizer, args, state, deadline, log, checkpoint,
                                       show)
        progress.close()
    finally:
        pool.close()
        log_file.close()
    if state["best"] is None or state["update"] % args.eval_every:
        checkpoint()
    plot_curve(paths["log.csv"], paths["curve.png"])
    if args.export:
        net.load_state_dict(torch.load(paths["best.pt"]))
        export_actor(net, args.export, {
            "setting": {"source": args.source, "target": args.target.value, "boxes": args.boxes},
            "command": " && ".join(state["commands"]),
            "seed": args.seed, "training_minutes": round(state["minutes"], 2),
            "behaviour_cloning_minutes": args.bc_minutes, "behaviour_cloning_teacher": args.bc_teacher,
            "ppo_updates": state["update"],
            "ppo_transitions": state["steps"], "advantage": args.advantage,
            "weight_average": args.weight_average,
            "group_size": args.group_size if args.advantage == "group" else None,
            "distill_minutes": args.distill_minutes,
            "distill_k": args.distill_k, "distill_opening": args.distill_opening,
            "distill_rounds": state["distill_rounds"],
            "distill_states": state["distill_samples"], "validation": state["best"],
            "network": {"dim": args.dim, "heads": args.heads, "feasibility": args.feasibility,
                        "precedence_attention": args.precedence_attention,
                        "joint_pairs": args.joint_pairs, "cross_layers": args.cross_layers},
            "action": args.action, "constrained_ems": args.constrained_ems,
            "packing_corners": args.packing_corners, "observation": args.observation,
            "initialised_from": args.init_from or None})
    return state["best"]


def main(argv=None) -> int:
    best = train(parse_args(argv), argv)
    print(f"best validation: {best}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
