"""The stage datasets through LeRobot's real path: LeRobotDataset with delta indices, DataLoader,
a policy preprocessor from LeRobot's factory, check.py, the dataset card and shard merging."""

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch

from lerobot_muvla.data import features as F
from lerobot_muvla.data.check import check_dataset
from lerobot_muvla.data.fixture import build_fixture
from lerobot_muvla.data.rewards import rtg
from lerobot_muvla.data.stages import BuildConfig, build_stages
from lerobot_muvla.model.tokenizer import decode_text, load_tokenizer

ROOT = Path(__file__).resolve().parents[1]
H = [-0.3, -0.2, -0.1, 0.0]  # observations t-3..t at 10 fps
A = [0.0, 0.1, 0.2, 0.3]  # actions t..t+3


@pytest.fixture(scope="module")
def fx(tmp_path_factory):
    return build_fixture(tmp_path_factory.mktemp("fixture"))


def _script(name):
    spec = importlib.util.spec_from_file_location(f"ds_{name}", ROOT / "dataset_scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _dataset(root, **kw):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{Path(root).name}", root=root, video_backend="pyav", **kw)


def _deltas(ds, extra=()):
    obs = [k for k in ds.meta.features if k.startswith("observation.")]
    return {**{k: H for k in obs}, "action": A, **{k: A for k in extra}}


def test_delta_indices_shapes_and_pad_masks(fx):
    ds = _dataset(fx["stage2"], delta_timestamps=_deltas(_dataset(fx["stage2"])))
    eps = ds.meta.episodes
    first, last = int(eps["dataset_from_index"][0]), int(eps["dataset_to_index"][0]) - 1
    s0, s1 = ds[first], ds[last]
    for key in (F.RGB, F.MAP, F.STATE, F.DESCRIPTION_IDS):
        assert s0[f"{key}_is_pad"].tolist() == [True, True, True, False]  # episode start
        if last - first >= 3:
            assert s1[f"{key}_is_pad"].tolist() == [False] * 4
    assert s1["action_is_pad"].tolist() == [False, True, True, True]  # episode end
    assert s0["action_is_pad"].tolist() == [False] * 4
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=5, shuffle=False)))
    assert batch[F.RGB].shape == (5, 4, 3, 128, 128) and batch[F.MAP].shape == (5, 4, 3, 128, 128)
    assert batch[F.RGB].dtype == torch.float32 and 0.0 <= batch[F.RGB].min() and batch[F.RGB].max() <= 1.0
    assert batch[F.STATE].shape == (5, 4, 3) and batch["action"].shape == (5, 4)
    length = ds.meta.features[F.DESCRIPTION_IDS]["shape"][0]
    assert batch[F.DESCRIPTION_IDS].shape == (5, 4, length) and batch[F.DESCRIPTION_IDS].dtype == torch.int64
    assert batch["task"][0].startswith("Find a ") and batch["task"][0].endswith(".")
    assert set(torch.unique(batch["action"]).tolist()) <= {0.0, 1.0, 2.0, 3.0}


def test_no_padded_history_sample_of_a_stop_clip_reaches_its_stop(fx):
    """Stop clips start LeRobot episodes: their first samples have padded history. None of those may
    see the clip's STOP in its action chunk, or the policy learns to stop 4 steps into every episode;
    and they are marked history-only (no action loss), the 4 samples whose chunk reaches the STOP not."""
    ds = _dataset(fx["stage2"], delta_timestamps=_deltas(_dataset(fx["stage2"]), extra=()))
    eps = _episodes(fx["stage2"])
    clips = eps[eps["muvla/augmented"] & (eps["length"] == 7)]
    assert len(clips) > 0
    for start, end in zip(clips["dataset_from_index"], clips["dataset_to_index"], strict=True):
        for i in range(int(start), int(end)):
            item = ds[i]
            chunk = item["action"][~item["action_is_pad"]]
            padded = bool(item[f"{F.RGB}_is_pad"].any())
            if padded:
                assert not (chunk == 0).any(), f"frame {i}: padded history, STOP in its chunk"
            assert bool(item[F.HISTORY_ONLY]) == padded, f"frame {i}: history-only flag"
        assert (ds[int(end) - 1]["action"][0] == 0).item()
    real = eps[~eps["muvla/augmented"]]
    for start, end in zip(real["dataset_from_index"], real["dataset_to_index"], strict=True):
        assert not any(bool(ds[i][F.HISTORY_ONLY]) for i in range(int(start), int(end)))


def test_text_reaches_the_policy_through_lerobot_train_preprocessor(fx):
    """LeRobotDataset (delta indices [-3..0] / [0..3]) -> DataLoader -> LeRobot's own preprocessor
    factory (rename, batch, device, normalise with the dataset's stats; batch_to_transition /
    transition_to_batch) -> the batch forward sees holds every sample's D_t as token ids."""
    from lerobot.configs.types import FeatureType
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.processor.converters import batch_to_transition, transition_to_batch
    from lerobot.utils.feature_utils import dataset_to_policy_features

    for stage in ("stage1", "stage2", "stage3"):
        ds = _dataset(
            fx[stage], delta_timestamps=_deltas(_dataset(fx[stage]), extra=[F.REWARD] * (stage == "stage3"))
        )
        feats = dataset_to_policy_features(ds.meta.features)
        cfg = ACTConfig(
            device="cpu",
            input_features={k: v for k, v in feats.items() if v.type is not FeatureType.ACTION},
            output_features={k: v for k, v in feats.items() if v.type is FeatureType.ACTION},
        )  # ACT normalises STATE with MEAN_STD: the text ids are STATE-typed features
        pre, _ = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
        assert pre.to_transition is batch_to_transition and pre.to_output is transition_to_batch
        loader = torch.utils.data.DataLoader(
            ds, batch_size=8, shuffle=True, generator=torch.Generator().manual_seed(1)
        )
        batch = next(iter(loader))
        raw_state = batch[F.STATE].clone()
        out = pre(batch)
        assert not torch.allclose(out[F.STATE], raw_state)  # the normaliser did run
        assert F.DESCRIPTION_TEXT not in out  # top-level strings never reach forward ...
        tok = load_tokenizer()
        keys = [k for k in F.TEXT_ID_KEYS if k in ds.meta.features]
        assert keys == ([F.DESCRIPTION_IDS, F.COT_IDS] if stage == "stage1" else [F.DESCRIPTION_IDS])
        for key, text_key in zip(keys, (F.DESCRIPTION_TEXT, F.COT_TEXT), strict=False):
            ids = out[key]  # ... but their ids do, unchanged, for every sample
            assert ids.dtype == torch.int64 and ids.shape[:2] == (8, 4)
            for i, index in enumerate(out["index"].tolist()):
                text = ds.hf_dataset[index][text_key]
                want = tok(text, add_special_tokens=False)["input_ids"]
                got = ids[i, -1]
                assert got[: len(want)].tolist() == want and bool(
                    (got[len(want) :] == tok.pad_token_id).all()
                )
                assert tok(decode_text(tok, got), add_special_tokens=False)["input_ids"] == want
        if stage == "stage3":
            assert out[F.REWARD].shape == (8, 4) and "next.reward_is_pad" in out
            assert F.DISTANCE not in out  # privileged: never reaches the policy


def test_ids_would_be_garbled_with_statistics(fx):
    """Why the id features carry no stats: with them, LeRobot's normaliser rewrites the ids."""
    from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
    from lerobot.processor import NormalizerProcessorStep

    ds = _dataset(fx["stage2"])
    assert F.DESCRIPTION_IDS not in ds.meta.stats and F.STATE in ds.meta.stats
    ids = torch.as_tensor(np.stack([ds.hf_dataset[i][F.DESCRIPTION_IDS] for i in range(3)]))
    feat = {F.DESCRIPTION_IDS: PolicyFeature(type=FeatureType.STATE, shape=(ids.shape[1],))}
    norm_map = {FeatureType.STATE: NormalizationMode.MEAN_STD}
    keep = NormalizerProcessorStep(features=feat, norm_map=norm_map, stats=ds.meta.stats)
    assert torch.equal(keep._normalize_observation({F.DESCRIPTION_IDS: ids}, False)[F.DESCRIPTION_IDS], ids)
    stats = {F.DESCRIPTION_IDS: {"mean": ids.float().mean(0).numpy(), "std": ids.float().std(0).numpy() + 1}}
    garble = NormalizerProcessorStep(features=feat, norm_map=norm_map, stats=stats)
    assert not torch.equal(
        garble._normalize_observation({F.DESCRIPTION_IDS: ids}, False)[F.DESCRIPTION_IDS], ids
    )


def _frames(root):
    return pd.concat(pd.read_parquet(p) for p in sorted((Path(root) / "data").rglob("*.parquet")))


def _episodes(root):
    return pd.concat(
        pd.read_parquet(p) for p in sorted((Path(root) / "meta" / "episodes").rglob("*.parquet"))
    )


def test_stage_contents(fx):
    s1, s2, s3 = (_dataset(fx[s]) for s in ("stage1", "stage2", "stage3"))
    assert {F.MAP, F.DESCRIPTION_IDS, F.COT_IDS, F.COT_TEXT, F.FACTS_TEXT} <= set(s1.meta.features)
    assert s1.hf_dataset[0][F.COT_TEXT].startswith("[template] Trajectory:")
    assert not any(k.startswith("observation.") and "distance" in k for k in s3.meta.features)
    for s in (s1, s2, s3):
        assert s.meta.features[F.ACTION] == {"dtype": "float32", "shape": (1,), "names": ["action_id"]}
    # stage 3: z-scored rewards per episode, RTG of next.reward, d_t from the trajectory
    f3 = _frames(fx["stage3"])
    for _, g in f3.groupby("episode_index"):
        for col in (F.REWARD, *F.REWARD_COLUMNS.values()):
            r = g[col].to_numpy(np.float64)
            assert abs(r.mean()) < 1e-5 and (abs(r.std() - 1) < 1e-4 or np.all(r == 0)), col
        np.testing.assert_allclose(g[F.RTG], rtg(g[F.REWARD].to_numpy(), 4, 0.9), atol=1e-6)
        np.testing.assert_array_equal(g[F.REWARD], g[F.REWARD_COLUMNS["progress4"]])
        assert bool(g[F.DONE].iloc[-1]) and not g[F.DONE].iloc[:-1].any()
    # stage 2: stop augmentation to >= 10 % with clips that point at their source episode
    f2, e2 = _frames(fx["stage2"]), _episodes(fx["stage2"])
    trained = ~f2[F.HISTORY_ONLY].astype(bool)  # the share counts the frames with an action loss
    assert (f2[trained][F.ACTION] == 0).mean() >= 0.10 > (f3[F.ACTION] == 0).mean()
    assert (~trained).sum() > 0 and F.HISTORY_ONLY not in f3.columns
    clips = e2[e2["muvla/augmented"]]
    assert len(clips) > 0 and (clips["length"] <= 7).all()
    src = e2.set_index("episode_index").loc[clips["muvla/source_episode"]]
    assert src["muvla/success"].all() and not src["muvla/augmented"].any()
    real = e2[~e2["muvla/augmented"]]
    assert set(real["muvla/source"]) == {"oracle", "oracle+missed", "oracle+eps:0.3"}
    assert {"muvla/agent", "muvla/success", "muvla/spl", "muvla/house_seed", "muvla/goal"} <= set(e2.columns)
    assert (real["muvla/house_seed"] < 100_000).all()  # train-split houses only


def test_check_accepts_then_rejects_nan_reward_and_action_7(fx, tmp_path, capsys):
    check = _script("check")
    assert check.main([str(fx["stage3"])]) == 0
    card = (fx["stage3"] / "README.md").read_text()
    assert (
        "LeRobot" in card and "`next.reward`" in card and "oracle+missed" in card and "build_fixture" in card
    )
    bad = tmp_path / "bad"
    shutil.copytree(fx["stage3"], bad)
    path = sorted((bad / "data").rglob("*.parquet"))[0]
    table = pq.read_table(path)
    df = table.select([F.REWARD, F.ACTION, "episode_index", "frame_index"]).to_pandas()
    df.loc[(df["episode_index"] == 1) & (df["frame_index"] == 3), F.REWARD] = np.nan
    df.loc[(df["episode_index"] == 2) & (df["frame_index"] == 0), F.ACTION] = 7.0
    for col in (F.REWARD, F.ACTION):
        i = table.schema.get_field_index(col)
        table = table.set_column(i, table.schema.field(i), pa.array(df[col].to_numpy(np.float32)))
    pq.write_table(table, path)
    capsys.readouterr()
    assert check.main([str(bad), "--no-card"]) == 1
    err = capsys.readouterr().err
    assert "episode 1, column next.reward: 1 non-finite value(s), first at frame 3" in err
    assert "episode 2, column action: action id 7 at frame 0 outside 0..3" in err
    violations, _ = check_dataset(bad)
    assert {(v.episode, v.column) for v in violations} >= {(1, F.REWARD), (2, F.ACTION)}


def test_ablation_switches_and_reward_choice(fx, tmp_path):
    out = tmp_path / "abl"
    report = build_stages(
        BuildConfig(
            trajectories=[str(fx["trajectories"])],
            out=str(out),
            stages=("stage1",),
            with_cot=False,
            progress=False,
        )
    )
    feats = _dataset(report["stage1"]["root"]).meta.features
    assert F.DESCRIPTION_IDS in feats and F.COT_IDS not in feats and F.COT_TEXT not in feats
    with pytest.raises(ValueError, match="without a target"):
        BuildConfig(trajectories=["x"], out="y", with_cot=False, with_description=False)
    with pytest.raises(FileExistsError):
        build_stages(
            BuildConfig(
                trajectories=[str(fx["trajectories"])], out=str(out), stages=("stage1",), progress=False
            )
        )


def test_merge_shards_with_lerobot_aggregation(fx, tmp_path):
    merge = _script("merge")
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        shutil.copytree(fx["stage2"], d / "stage2")
    assert merge.main(["--out", str(tmp_path / "m"), str(a), str(b)]) == 0
    root = tmp_path / "m" / "stage2"
    ds = _dataset(root)
    one = _dataset(fx["stage2"])
    assert ds.meta.total_episodes == 2 * one.meta.total_episodes and len(ds) == 2 * len(one)
    e = _episodes(root)
    n = one.meta.total_episodes
    second = e[(e["episode_index"] >= n) & e["muvla/augmented"]]
    assert (second["muvla/source_episode"] >= n).all()  # re-based into the second half
    violations, summary = check_dataset(root)
    assert not violations and summary["stop_share"] >= 0.10
    merged = json.loads((root / "meta" / "muvla.json").read_text())["stop_augmentation"]
    single = json.loads((fx["stage2"] / "meta" / "muvla.json").read_text())["stop_augmentation"]
    assert merged["trained_frames_after"] == 2 * single["trained_frames_after"]
    assert merged["share_after"] == single["share_after"] == summary["stop_share"]


def test_scripts_have_help(capsys):
    for name in ("collect", "build_stages", "check", "merge"):
        with pytest.raises(SystemExit) as exit_info:
            _script(name).main(["--help"])
        assert exit_info.value.code == 0
        assert "usage:" in capsys.readouterr().out


def test_skipping_text_id_statistics_writes_the_same_dataset(fx, tmp_path, monkeypatch):
    """The LeRobot writer stops LeRobot from computing per-episode statistics of the token-id
    features (dropped afterwards anyway; most of its build time): same data, stats and episodes."""
    import contextlib

    import lerobot_muvla.data.writer as writer

    def build(out):
        cfg = BuildConfig(
            trajectories=[str(fx["trajectories"])],
            out=str(out),
            stages=("stage2",),
            progress=False,
            writer="lerobot",
        )
        return Path(build_stages(cfg)["stage2"]["root"])

    fast = build(tmp_path / "fast")
    monkeypatch.setattr(writer, "_no_stats_for", lambda keys: contextlib.nullcontext())
    plain = build(tmp_path / "plain")
    for rel in ("meta/stats.json", "meta/info.json"):
        assert json.loads((fast / rel).read_text()) == json.loads((plain / rel).read_text()), rel
    for part in ("data", "meta/episodes"):
        files = sorted(p.relative_to(fast) for p in (fast / part).rglob("*.parquet"))
        assert files == sorted(p.relative_to(plain) for p in (plain / part).rglob("*.parquet"))
        for f in files:
            assert pq.read_table(fast / f).equals(pq.read_table(plain / f)), f
