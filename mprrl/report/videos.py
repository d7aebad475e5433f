"""The rollout videos: one panel per method, its best seed's deterministic policy on the first evaluation
episode's initial state."""
from mprrl import infra  # noqa: F401  (first: pins the CPU numerics before numpy and torch load)
from mprrl import loading
import io
import sys

from PIL import Image, ImageDraw, ImageFont

from mprrl.infra import artifacts, run_store
from mprrl.learners import nets, rollout, weights
from mprrl.methods import METHODS, rule_inputs, skill_model_path, weighted_prior_rule
from mprrl.report.runs import best_seed


def label_frame(image, lines):
    """Draw text lines [(text, colour)] at the top left of an RGB PIL image, on a white backing."""
    draw, font = ImageDraw.Draw(image), ImageFont.load_default(size=11)
    y = 2
    for text, colour in lines:
        box = draw.textbbox((4, y), text, font=font)
        draw.rectangle((box[0] - 2, box[1] - 1, box[2] + 2, box[3] + 1), fill="white")
        draw.text((4, y), text, fill=colour, font=font)
        y = box[3] + 3
    return image


def gif_bytes(frames, duration_ms, hold_ms=1500):
    """An animated GIF of RGB PIL frames with one palette for all (from the first and the last frame)."""
    first, last = frames[0], frames[-1]
    both = Image.new("RGB", (first.width, 2 * first.height))
    both.paste(first, (0, 0))
    both.paste(last, (0, first.height))
    palette = both.quantize(colors=96, method=Image.Quantize.MEDIANCUT)
    indexed = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    buf = io.BytesIO()
    indexed[0].save(buf, format="GIF", save_all=True, append_images=indexed[1:], loop=0,
                    duration=[duration_ms] * (len(frames) - 1) + [hold_ms])
    return buf.getvalue()


def outcome_label(ep, episode_info):
    """The last frame's label: success (green) or not (red), with the episode's EPISODE_INFO values."""
    values = "".join(f", {key} {ep[key]:.3g}" for key in episode_info)
    return (f"success, step {ep['steps']}{values}", "green") if ep["success"] else \
        (f"no success{values}", "red")


def rollout_video(cfg, domain, case, runs, results_dir, rows):
    """Draw rollout_<case>.gif, one panel per method of rl.methods, and append a row per method to
    `rows`; return None, or why it could not.

    Each method's best complete seed (last evaluation's success rate, then return) is rebuilt from its
    checkpoint.pt (rollout.deterministic_actor) and run from the initial state of the first evaluation
    episode (artifacts.eval_reset_seeds): stage 04's evaluation episode. A frame every
    plots.video_every steps and the last; a method that finishes early holds its last frame; played
    in real time (env.metadata render_fps)."""
    width = cfg.plots.video_width
    env = domain.make_env(case, cfg.env, render_mode="rgb_array")
    panels, skill_models = [], {}
    for method in cfg.rl.methods:
        run = best_seed(runs.get((case, method), []))
        missing = [path for path in acting_inputs(cfg, case, method) if not path.exists()]
        if run is not None and missing:  # e.g. the peg's yaw table in a fresh clone: 03b's, not in the input store
            print(f"WARNING: rollout of {case}/{method} skipped: no {missing[0]} (made by "
                  f"{artifacts._maker(missing[0], None)})", file=sys.stderr)
            continue
        checkpoint = None if run is None else run.acting_checkpoint()  # read only for a panel that can be drawn
        if checkpoint is None:
            continue
        if "critic" not in checkpoint["agent"] and restores_critic(method):
            print(f"WARNING: rollout of {case}/{method} skipped: its weight rule is restored with the run's critic, "
                  f"which the run store's {run_store.POLICY} does not keep (its checkpoint.pt would draw it)",
                  file=sys.stderr)
            continue
        skill_model = None
        if METHODS[method].learner == "skill":
            path = skill_model_path(cfg, case, method)
            if not path.exists():
                print(f"WARNING: rollout of {case}/{method} skipped: no {path}", file=sys.stderr)
                continue
            if path not in skill_models:
                skill_models[path] = loading.skill_model(path)
            skill_model = skill_models[path]
        frames, row = rollout_panel(cfg, env, case, method, run, checkpoint, skill_model)
        panels.append(frames)
        rows.append(dict(case=case, **row))
    env.close()
    if not panels:
        return f"no complete RL run with a checkpoint.pt or a stored {run_store.POLICY}"
    duration = round(1000 * cfg.plots.video_every / env.metadata["render_fps"])
    grid = tile_panels(panels, width, width * 3 // 4)
    artifacts.write_bytes(results_dir / f"rollout_{case}.gif", gif_bytes(grid, duration))
    return None


def restores_critic(method):
    """The method acts with a weight rule that rollout.restore_rule attaches the run's critic to (weights.CRITIC_RULES,
    with the weighted-prior start: the pooled start's actor reads no weights)."""
    spec = METHODS[method]
    return spec.start == "weighted_prior" and spec.weights in weights.CRITIC_RULES


def acting_inputs(cfg, case, method):
    """The files the weight rule of a weighted-prior-start method reads to act (methods.rule_inputs); [] for every
    other method, whose actor reads no weights."""
    return rule_inputs(cfg, case, method) if METHODS[method].start == "weighted_prior" else []


def rollout_panel(cfg, env, case, method, run, checkpoint, skill_model):
    """One method's labelled frames of its evaluation episode, and the episode's row for rollouts.csv."""
    every, width = cfg.plots.video_every, cfg.plots.video_width
    height, reset_seed = width * 3 // 4, artifacts.eval_reset_seeds(cfg.seed, 1)[0]
    act = rollout.deterministic_actor(checkpoint, METHODS[method], skill_model,
                                      weighted_prior_rule(cfg, case, method))
    shots = []

    def grab(t, info):
        if t % every == 0:
            shots.append((t, env.render(width, height)))
    ep = rollout.episode(env, act, reset_seed, on_step=grab)
    if shots[-1][0] != ep["steps"]:
        shots.append((ep["steps"], env.render(width, height)))  # the episode's last state
    outcome = outcome_label(ep, env.EPISODE_INFO)
    text = lambda t: [(f"{method} (seed {run.seed})", "black"), (f"step {t}", "black")] + \
        ([outcome] if t == ep["steps"] else [])
    frames = [label_frame(Image.fromarray(img), text(t)) for t, img in shots]
    return frames, dict(method=method, seed=run.seed, reset_seed=reset_seed, steps=ep["steps"],
                        success=ep["success"], **{key: ep[key] for key in env.EPISODE_INFO},
                        episode_return=ep["return"], frames=len(shots))


def tile_panels(panels, width, height, max_cols=4):
    """One frame per time step: the methods' panels side by side, max_cols a row; a finished panel holds."""
    cols = min(max_cols, len(panels))
    grid = [Image.new("RGB", (cols * width, -(-len(panels) // cols) * height), "white")
            for _ in range(max(map(len, panels)))]
    for i, frames in enumerate(panels):
        for j, tile in enumerate(grid):
            tile.paste(frames[min(j, len(frames) - 1)], ((i % cols) * width, (i // cols) * height))
    return grid
