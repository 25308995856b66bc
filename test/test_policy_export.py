"""Export of the actor, the loader's errors, and the ``tapnet++`` policies in the benchmark."""
import copy
import json

import numpy as np
import pytest
import torch

from tapnet_policy.baselines import GreedyEMS, greedy_ems_of_each_state
from tapnet_policy import ppo
from tapnet_policy.bench import run_benchmark
from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.export import META_FILE, export_actor, read_manifest
from tapnet_policy.export import main as export_main
from tapnet_policy.features import EMS_FEATURES_OF_LAYOUT, LAYOUT_VERSION, PAIR_FEATURES_OF_LAYOUT, collate
from tapnet_policy.instances import make_instances
from tapnet_policy.learned import NetworkPolicy, argmax_pair
from tapnet_policy.network import Actor, NetworkConfig, TapNetPP
from tapnet_policy.policies import make_policy, shipped_model
from tapnet_policy.policy_io import ModelFileError, exported_weights, load_policy
from tapnet_policy.search import rollout_scores
from tapnet_policy.settings import Target

from test_policy_network import seeded_states

torch.set_num_threads(1)
SETTING = {"setting": {"source": "rand", "target": "multi-last", "boxes": 12}}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """An untrained network and its export (``models/tapnet-pp-test.pt`` in a temporary folder)."""
    torch.manual_seed(3)
    net = TapNetPP(NetworkConfig()).eval()
    path = tmp_path_factory.mktemp("models") / "tapnet-pp-test.pt"
    export_actor(net, str(path), SETTING)
    return net, path


def test_export__scripted_actor_picks_the_eager_action_on_100_states(exported):
    net, path = exported
    loaded, eager = load_policy(str(path)), Actor(net)
    states = seeded_states(100, n_boxes=12, seed=5)
    assert [argmax_pair(loaded, f) for f in states] == [argmax_pair(eager, f) for f in states]
    x = collate(states[:10])
    with torch.no_grad():
        torch.testing.assert_close(loaded(**x), eager(**x))


def test_export__manifest_lists_the_model_with_its_layout(exported):
    _, path = exported
    entry = read_manifest(str(path.parent / "manifest.json"))["models"]["tapnet-pp-test.pt"]
    assert entry["layout_version"] == LAYOUT_VERSION and entry["setting"]["target"] == "multi-last"
    assert load_policy(str(path)).meta.items() <= entry.items()


def test_load_policy__missing_file_is_named(tmp_path):
    with pytest.raises(ModelFileError, match="no such model file"):
        load_policy(str(tmp_path / "absent.pt"))


def test_load_policy__corrupt_file_is_refused(tmp_path):
    path = tmp_path / "corrupt.pt"
    path.write_bytes(b"not a zip archive at all")
    with pytest.raises(ModelFileError, match="not a readable TAP-Net\\+\\+ model file"):
        load_policy(str(path))


def test_load_policy__other_layout_is_refused(exported, tmp_path):
    net, _ = exported
    path = tmp_path / "old.pt"
    torch.jit.script(Actor(net)).save(str(path), _extra_files={META_FILE: json.dumps({"layout_version": 0})})
    with pytest.raises(ModelFileError, match="observation layout 0"):
        load_policy(str(path))


@pytest.mark.parametrize("layout, joint", [(1, False), (2, False), (2, True), (3, False)])
def test_load_policy__older_layout_model_reads_only_its_own_features(tmp_path, layout, joint):
    """Layouts 2 and 3 appended pair features, layout 4 EMS features; an older model (its rest MLP
    or EMS encoder narrower) is served its first ones, and fine-tuning it, also into a network whose
    pair MLP reads ``S_j`` and ``T_k``, starts from exactly its choices."""
    torch.manual_seed(6)
    old = TapNetPP(NetworkConfig()).eval()
    width, ems_width = PAIR_FEATURES_OF_LAYOUT[layout], EMS_FEATURES_OF_LAYOUT[layout]
    old.rest[0] = torch.nn.Linear(width, old.rest[0].out_features)
    old.space_encoder[0] = torch.nn.Linear(ems_width, old.space_encoder[0].out_features)
    path = tmp_path / f"layout{layout}.pt"
    torch.jit.script(Actor(old)).save(str(path), _extra_files={META_FILE: json.dumps({"layout_version": layout})})
    states = seeded_states(8, n_boxes=12, seed=2)
    x = collate(states)
    with torch.no_grad():
        expected = Actor(old)(**{**x, "pairs": x["pairs"][..., :width], "ems": x["ems"][..., :ems_width]})
        torch.testing.assert_close(load_policy(str(path))(**x), expected)
        tuned = TapNetPP(NetworkConfig(joint_pairs=joint)).eval()
        tuned.load_state_dict(exported_weights(str(path), tuned.rest[0].in_features))
        torch.testing.assert_close(Actor(tuned)(**x), expected)


def test_export__joint_pair_network_scripts_to_the_eager_logits(tmp_path):
    torch.manual_seed(8)
    net = TapNetPP(NetworkConfig(joint_pairs=True)).eval()
    path = tmp_path / "tapnet-pp-joint.pt"
    export_actor(net, str(path), SETTING)
    x = collate(seeded_states(10, n_boxes=12, seed=4))
    with torch.no_grad():
        torch.testing.assert_close(load_policy(str(path))(**x), Actor(net)(**x))
    with pytest.raises(ModelFileError, match="pair MLP reads"):
        exported_weights(str(path), TapNetPP(NetworkConfig()).rest[0].in_features)


def test_load_policy__file_without_metadata_is_refused(exported, tmp_path):
    net, _ = exported
    path = tmp_path / "bare.pt"
    torch.jit.script(Actor(net)).save(str(path))
    with pytest.raises(ModelFileError, match="no tapnet.json metadata"):
        load_policy(str(path))


def test_make_policy__tapnet_pp_file_runs_in_the_benchmark(exported):
    _, path = exported
    doc = run_benchmark(make_instances("rand", 2, 12, 0), make_policy(f"tapnet++:{path}"),
                        EnvConfig(target=Target.MULTI_LAST), progress=False)
    assert [r["packed"] for r in doc["instances"]] == [12, 12]
    assert all(0 < r["C"] <= 1 and r["N_t"] >= 1 for r in doc["instances"])


def test_make_policy__plain_tapnet_pp_picks_the_manifest_model_of_the_setting(exported):
    _, path = exported
    assert shipped_model("rand", Target.MULTI_LAST, models_dir=str(path.parent)) == str(path)
    with pytest.raises(ValueError, match="no shipped tapnet\\+\\+ model for rand single"):
        shipped_model("rand", Target.SINGLE, models_dir=str(path.parent))
    with pytest.raises(ValueError, match="needs the source and target"):
        make_policy("tapnet++")


def test_network_policy__state_without_valid_pair_raises_no_feasible_placement(exported):
    net, _ = exported
    env = TapEnv()
    env.reset(make_instances("rand", 1, 5, 0)[0])
    env.observation.valid[:] = False
    with pytest.raises(ValueError, match="no feasible placement"):
        NetworkPolicy(Actor(net), "tapnet++").select(env)


def test_search__never_ends_worse_than_argmax_and_k1_is_argmax(exported):
    _, path = exported
    instances, config = make_instances("rand", 2, 8, 1), EnvConfig(target=Target.MULTI_LAST)
    runs = {spec: run_benchmark(instances, make_policy(spec), config, progress=False)["instances"]
            for spec in (f"tapnet++:{path}", f"tapnet++-search:{path}@1", f"tapnet++-search:{path}@3")}
    plain, k1, k3 = runs.values()
    assert k1 == plain
    assert all((-s["N_t"], s["C"]) >= (-a["N_t"], a["C"]) for s, a in zip(k3, plain))
    assert make_policy(f"tapnet++-search:{path}@3").k == 3
    with pytest.raises(ValueError, match="is not K, K/D, KhH or K/DhH"):
        make_policy(f"tapnet++-search:{path}@many")


def test_search__limited_to_container_openings_is_argmax_after_them_and_never_worse(exported):
    _, path = exported
    config = EnvConfig(target=Target.MULTI_LAST)
    opening = make_policy(f"tapnet++-search:{path}@3/2")
    assert (opening.k, opening.opening) == (3, 2)
    argmax = make_policy(f"tapnet++:{path}")
    for instance in make_instances("rand", 2, 8, 1):
        env, plain = TapEnv(config), TapEnv(config)
        env.reset(instance)
        plain.reset(instance)
        while not env.done:
            pair = opening.select(env)
            if len(env.containers[-1].placements) >= 2:
                assert pair == argmax.select(env)
            env.step(*pair)
        while not plain.done:
            plain.step(*argmax.select(plain))
        searched, base = env.metrics(), plain.metrics()
        assert (-searched.N_t, searched.C) >= (-base.N_t, base.C)
    for bad in ("@3/", "@3/x", "@3/0", "@3h", "@3h0", "@3/1h0"):
        with pytest.raises(ValueError, match="K, K/D, KhH or K/DhH|at least 1 placement|at least 1 step"):
            make_policy(f"tapnet++-search:{path}{bad}")


def test_search__a_horizon_stops_the_rollouts_and_one_past_the_end_changes_nothing(exported):
    _, path = exported
    instances, config = make_instances("rand", 2, 8, 1), EnvConfig(target=Target.MULTI_LAST)
    capped = make_policy(f"tapnet++-search:{path}@3/1h2")
    assert (capped.k, capped.opening, capped.horizon) == (3, 1, 2)
    runs = {spec: run_benchmark(instances, make_policy(spec), config, progress=False)["instances"]
            for spec in (f"tapnet++-search:{path}@3", f"tapnet++-search:{path}@3h8")}
    assert runs[f"tapnet++-search:{path}@3"] == runs[f"tapnet++-search:{path}@3h8"]  # 8 boxes: 7 steps at most
    env = TapEnv(config)
    env.reset(instances[0])
    trials = [copy.deepcopy(env) for _ in range(2)]
    rollout_scores(capped.scorer, trials, horizon=2)
    assert [len(sum(t.placements, [])) for t in trials] == [2, 2] and not any(t.done for t in trials)


def test_export_main__benchmarks_the_model_into_its_manifest_entry(exported, capsys):
    _, path = exported
    assert export_main([str(path), "--count", "1"]) == 0
    entry = read_manifest(str(path.parent / "manifest.json"))["models"]["tapnet-pp-test.pt"]
    assert entry["benchmark"]["instances"] == "make_instances('rand', 1, 12, seed=0)"
    assert entry["benchmark"]["summary"]["packed"]["mean"] == 12.0
    assert entry["layout_version"] == LAYOUT_VERSION


@pytest.mark.parametrize("target", ["single", "multi-last"])
def test_make_policy__plain_tapnet_pp_finds_the_shipped_rand_model(target):
    policy = make_policy("tapnet++", target=target, source="rand")
    assert policy.scorer.meta["setting"] == {"source": "rand", "target": target, "boxes": 20}


def test_make_policy__search_budget_with_the_shipped_model():
    policy = make_policy("tapnet++-search@2", target="multi-last", source="rand")
    assert policy.k == 2 and policy.scorer.meta["setting"]["target"] == "multi-last"
    with pytest.raises(ValueError, match="only tapnet\\+\\+-search takes a budget"):
        make_policy("tapnet++@2", target="multi-last", source="rand")


def test_learned_policy__decides_on_a_restored_live_cell_state():
    """The cell's policy node restores the env from a perceived scene (no instance): the shipped model
    must still choose a valid pair there."""
    import numpy as np

    from tapnet_perception.precedence import extract_precedence
    from tapnet_policy.env import TapEnv
    from tapnet_policy.policies import make_policy
    from tapnet_policy.settings import Target

    policy = make_policy("tapnet++", 0, target=Target.MULTI_LAST, source="rand")
    env = TapEnv()
    sizes = np.array([[30, 20, 10], [40, 40, 40], [25, 35, 45]])
    env.restore(sizes, extract_precedence(sizes, np.array([[0, 0, 0], [50, 0, 0], [0, 60, 0]])), [])
    j, k = policy.select(env)
    assert env.observation.valid[j, k]


def test_greedy_ems_of_each_state__one_valid_pair_per_placeable_state_and_greedy_among_them():
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST))
    env.reset(make_instances("rand", 1, 12, 4)[0])
    for _ in range(5):
        valid, best = env.observation.valid, greedy_ems_of_each_state(env)
        assert not (best & ~valid).any()
        np.testing.assert_array_equal(best.sum(axis=1), valid.any(axis=1).astype(int))
        j, k = GreedyEMS().select(env)
        assert best[j, k]
        env.step(j, k)


def test_make_policy__tapnet_baseline_chooses_the_state_and_greedy_ems_places_it(exported, tmp_path):
    _, pair_model = exported
    torch.manual_seed(4)
    state_model = tmp_path / "tapnet-test.pt"
    export_actor(TapNetPP(NetworkConfig()).eval(), str(state_model), {**SETTING, "action": "state"})
    policy = make_policy(f"tapnet:{state_model}")
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST))
    env.reset(make_instances("rand", 1, 12, 2)[0])
    while not env.done:
        j, k = policy.select(env)
        assert greedy_ems_of_each_state(env)[j, k]
        env.step(j, k)
    assert env.metrics().packed == 12
    with pytest.raises(ModelFileError, match="trained to choose a 'pair'"):
        make_policy(f"tapnet:{pair_model}")
    with pytest.raises(ModelFileError, match="trained to choose a 'state'"):
        make_policy(f"tapnet++:{state_model}")
    assert shipped_model("rand", Target.MULTI_LAST, "state", models_dir=str(tmp_path)) == str(state_model)


def test_export_main__serves_lets_plain_tapnet_pp_use_the_model_for_other_settings(exported, tmp_path):
    net, _ = exported
    path = tmp_path / "tapnet-pp-multi.pt"
    export_actor(net, str(path), SETTING)
    with pytest.raises(ValueError, match="no shipped tapnet\\+\\+ model for fix multi-all"):
        shipped_model("fix", Target.MULTI_ALL, models_dir=str(tmp_path))
    assert export_main([str(path), "--count", "1", "--serves", "fix-multi-all", "ppsg-multi-last"]) == 0
    assert shipped_model("fix", Target.MULTI_ALL, models_dir=str(tmp_path)) == str(path)
    assert shipped_model("ppsg", Target.MULTI_LAST, models_dir=str(tmp_path)) == str(path)
    with pytest.raises(ValueError, match="no shipped tapnet\\+\\+ model for fix single"):
        shipped_model("fix", Target.SINGLE, models_dir=str(tmp_path))
    with pytest.raises(SystemExit):
        export_main([str(path), "--serves", "fix-everything"])


def test_exported_weights__give_back_the_whole_network_for_fine_tuning(exported):
    net, path = exported
    weights = exported_weights(str(path), net.rest[0].in_features)
    assert weights.keys() == net.state_dict().keys()
    assert all(torch.equal(weights[k], v) for k, v in net.state_dict().items())


def test_load_widened__cross_attention_and_joint_pairs_start_from_the_models_choices(exported, tmp_path):
    net, path = exported
    wide = TapNetPP(NetworkConfig(joint_pairs=True, cross_layers=1)).eval()
    ppo.load_widened(wide, exported_weights(str(path), wide.rest[0].in_features), str(path))
    x = collate(seeded_states(8, n_boxes=12, seed=9))
    with torch.no_grad():
        torch.testing.assert_close(Actor(wide)(**x), Actor(net)(**x))
    torch.manual_seed(2)
    crossed = TapNetPP(NetworkConfig(cross_layers=1)).eval()
    for p in crossed.boxes_from_spaces.parameters():  # a trained cross block is no identity
        torch.nn.init.normal_(p, std=0.3)
    crossed_path = tmp_path / "tapnet-pp-cross.pt"
    export_actor(crossed, str(crossed_path), SETTING)
    with torch.no_grad():
        assert not torch.allclose(load_policy(str(crossed_path))(**x), Actor(net)(**x))
    with pytest.raises(ModelFileError, match="beyond the cross-attention blocks"):
        ppo.load_widened(TapNetPP(NetworkConfig()), exported_weights(str(crossed_path), net.rest[0].in_features),
                     str(crossed_path))


def test_tapnet_train__fine_tunes_into_cross_attention_and_records_it(exported, tmp_path):
    _, path = exported
    model = tmp_path / "tuned.pt"
    assert ppo.main(["--setting", "rand-multi-last", "--boxes", "6", "--num-envs", "2", "--rollout-steps", "4",
                     "--minibatch-size", "8", "--num-workers", "0", "--eval-every", "1", "--eval-instances", "1",
                     "--run-dir", str(tmp_path / "run"), "--minutes", "2", "--max-updates", "1",
                     "--init-from", str(path), "--cross-layers", "1", "--joint-pairs",
                     "--export", str(model)]) == 0
    meta = load_policy(str(model)).meta
    assert meta["network"]["cross_layers"] == 1 and meta["network"]["joint_pairs"]
    assert meta["initialised_from"] == str(path)
