"""The ``dualexpo`` command line."""

from __future__ import annotations

import argparse
import logging
import math
import re
import sys
from typing import List, Optional

from . import __version__

# --overwrite of every command that renders videos into a folder.
_OVERWRITE = "render again the finished videos other settings made (deleting them); without it: an error"
# --overwrite of the commands that write files of names they choose (``outputs``).
_OVERWRITE_FILES = (
    "replace the files of the names this run writes that exist already (an earlier run's); other files "
    "there stay as they are; without it: an error"
)


def _int_at_least(lo: int, note: str = ""):
    """An argparse ``type``: an integer >= ``lo``; anything else is argparse's usage error naming the
    option (exit 2). ``note`` says what ``lo`` means where it is special ("0: none")."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < lo:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lo}{note}, got {text!r}")
        return v

    parse.__name__ = f"integer >= {lo}"
    return parse


def _positive_float(text: str) -> float:
    """An argparse ``type``: a finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return v


def _add_dataclass_arguments(p: argparse.ArgumentParser, cls, skip=(), unset: bool = False, describe=None) -> None:
    """One option per field of ``cls`` that has a ``help`` (``--name-with-dashes``), with the type,
    default and choices of the dataclass, so that the command line cannot drift from it. ``unset``:
    every option defaults to None ("not given", for a precedence to resolve) and ``describe(field)``
    says in the help what stands in for it."""
    from dataclasses import fields

    for f in fields(cls):
        meta = f.metadata
        if "help" not in meta or f.name in skip:
            continue
        flag, default = "--" + f.name.replace("_", "-"), None if unset else f.default
        text = f"{meta['help']} ({describe(f) if unset else 'default: ' + _shown(f.default, meta)})"
        if meta.get("parse") is not None:
            p.add_argument(flag, default=None, help=text, metavar=meta["parse"])
        elif isinstance(f.default, bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text)
        else:
            p.add_argument(flag, type=type(f.default), default=default, choices=meta.get("choices"), help=text)


def _add_fusion_arguments(p: argparse.ArgumentParser, ablations: bool = True) -> None:
    """``--preset`` and the ``FusionConfig`` options, each None unless given, so that the one
    precedence applies (an option, then the preset, then the weights file, then the shipped preset)."""
    from .stereo.config import PRESETS, FusionConfig

    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default=None,
        help="all fusion switches at once: paper (Sec. 5 as written) or shipped (what the shipped weights "
        "run with); default: what the weights file records, else shipped",
    )
    _add_dataclass_arguments(
        p,
        FusionConfig,
        skip=() if ablations else FusionConfig.ABLATIONS,
        unset=True,
        describe=lambda f: f"shipped: {getattr(PRESETS['shipped'], f.name)}; paper: {f.default}",
    )


def _shown(value, meta) -> str:
    if "default_text" in meta:
        return meta["default_text"]
    if meta.get("parse") == "WxH" and value is not None:
        return f"{value[1]}x{value[0]}"  # the field is (height, width); the command line says WxH
    if meta.get("parse") == "LO,HI" and value is not None:
        return ",".join(str(v) for v in value)
    return str(value)


def _dataclass_values(args: argparse.Namespace, cls) -> dict:
    """The fields of ``cls`` from ``args`` (as ``_add_dataclass_arguments`` made them), parsed; an
    option given as text ("320x96", "0,3") not given falls back to the field's default."""
    from dataclasses import fields

    from .errors import InvalidValueError

    out = {}
    for f in fields(cls):
        if "help" not in f.metadata:
            continue
        v, parse = getattr(args, f.name), f.metadata.get("parse")
        if parse is not None and v is not None:
            sep, kind = ("x", int) if parse == "WxH" else (",", float)
            try:
                v = tuple(kind(x) for x in str(v).lower().split(sep))
            except ValueError:
                v = ()
            if parse == "WxH":
                v = v[::-1]  # WIDTHxHEIGHT on the command line, as every size there; (height, width) in the field
            if len(v) != 2:
                raise InvalidValueError(f"{f.name.replace('_', '-')}: expected {parse}, got {getattr(args, f.name)!r}")
        out[f.name] = f.default if v is None else v
    return out


def _fusion_switches(args: argparse.Namespace) -> dict:
    """The ``FusionConfig`` fields given on the command line."""
    from .stereo.config import FusionConfig

    return {k: getattr(args, k) for k in FusionConfig.names() if getattr(args, k, None) is not None}


def _demo(args: argparse.Namespace) -> int:
    from . import outputs
    from .demo import run_demo
    from .formation import CameraModel

    outputs.folder(args.out, "out")
    camera = CameraModel.paper() if args.camera == "paper" else CameraModel()
    s = run_demo(
        args.out,
        frames=args.frames,
        scene=args.scene,
        seed=args.seed,
        camera=camera,
        progress=not args.no_progress,
        depth=not args.no_depth,
        method=args.method,
    )
    from .demo import _text

    print(_text(s), end="")
    print(f"wrote {', '.join(s['files'])} to {args.out}/")
    return 0


def _dataset_generate(args: argparse.Namespace) -> int:
    from .data import generate
    from .data.dataset import parse_size

    if args.split == "middlebury":
        from .data.middlebury import generate_middlebury
        from .errors import InvalidValueError

        # The scenes keep their own size and have no street furniture: options that cannot apply.
        for flag, given in (("--size", args.size is not None), ("--no-furniture", args.no_furniture)):
            if given:
                raise InvalidValueError(
                    f"{flag}: does not apply to --split middlebury (the scenes' own size and content)"
                )
        st = generate_middlebury(
            args.out,
            frames=20 if args.frames is None else args.frames,
            seed=0 if args.seed is None else args.seed,
            videos=args.videos,
            overwrite=args.overwrite,
            progress=not args.no_progress,
        )
        print(f"middlebury: {st['rendered']} videos rendered, {st['skipped']} already done -> {st['out']}")
        return 0
    st = generate(
        args.out,
        args.split,
        videos=args.videos,
        frames=args.frames,
        size=parse_size(args.size) if args.size else None,  # None: the world's (dataset.WORLD_SIZE)
        seed=args.seed,
        workers=args.workers,
        progress=not args.no_progress,
        furniture=not args.no_furniture,
        overwrite=args.overwrite,
    )
    print(
        f"{st['split']} ({st['world']}): {st['rendered_videos']} videos rendered, {st['skipped_videos']} already done, "
        f"{st['wall_s']} s; {st['frames_per_s']} frames/s; {st['bytes_per_frame']} bytes/frame "
        f"({st['size'][0]}x{st['size'][1]}) -> {args.out}/{st['split']}"
    )
    return 0


def _dataset_show(args: argparse.Namespace) -> int:
    from .data.show import show

    path = show(args.dir, video=args.video, frame=args.frame, out=args.out)
    print(f"wrote {path}")
    return 0


def _camera_list(args: argparse.Namespace) -> int:
    from .camera.aravis import devices

    rows = devices()
    for did, addr, proto in rows:
        print(f"{did}\t{addr}\t{proto}")
    if not rows:
        print("dualexpo camera list: no cameras found", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _camera_run(args: argparse.Namespace) -> int:
    import math

    from . import camera, control
    from .errors import InvalidValueError

    for flag in ("exposure_ref_ms", "shutter_max_ms", "timeout"):
        v = getattr(args, flag)
        if not (math.isfinite(v) and v > 0):
            raise InvalidValueError(f"--{flag.replace('_', '-')}: expected a finite number > 0, got {v}")
    if args.frames < 1:
        raise InvalidValueError(f"--frames: expected an integer >= 1, got {args.frames}")
    from . import outputs

    outputs.folder(args.out, "out")
    if args.backend == "aravis":
        if not (args.left and args.right):
            print(
                "dualexpo camera run: --left and --right camera ids are required with --backend aravis", file=sys.stderr
            )
            return 2
        stereo = camera.open_stereo(
            "aravis",
            left_id=args.left,
            right_id=args.right,
            exposure_ref_s=args.exposure_ref_ms / 1e3,
            shutter_max_s=args.shutter_max_ms / 1e3,
            timeout_s=args.timeout,
        )
    else:
        from .data import open_dataset, synthetic_video

        if args.video:
            ds = open_dataset(args.video)
            if len(ds) == 0:
                raise InvalidValueError(f"--video: {args.video} has no finished video (no done.json)")
            video = ds[0]
        else:
            video = synthetic_video(args.seed, 20, (320, 96))
        stereo = camera.open_stereo("sim", video=video, seed=args.seed)
    lo, hi = stereo.ev_bounds()
    params = {"ev_min": lo, "ev_max": hi} if args.controller in ("adec", "average", "gradient", "neural") else {}
    ctl = control.make(args.controller, **params)
    try:
        s = camera.run(
            stereo,
            ctl,
            args.frames,
            args.out,
            save_every=args.save_every,
            progress=not args.no_progress,
            overwrite=args.overwrite,
        )
    except camera.CameraError as e:
        print(f"dualexpo camera run: stopped: {e} (log: {args.out}/frames.jsonl)", file=sys.stderr)
        return EXIT_FAILED
    print(f"{s['frames']} frames ({s['skipped']} skipped, {s['stopped']}); log in {args.out}/frames.jsonl")
    return 0


def _train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .data import generate, open_dataset
    from .data.dataset import THINGS_LIGHTING, parse_size

    # Checked before any rendering: a bad option is a named error at once.
    from .stereo.config import FusionConfig, get_config
    from .stereo.train import TrainConfig, train

    base = FusionConfig.preset(args.preset) if args.preset else FusionConfig()  # training's default: the paper's form
    cfg = TrainConfig(**_dataclass_values(args, TrainConfig), fusion=base.variant(**_fusion_switches(args)))
    model_cfg = get_config(args.config)
    root = Path(args.data)
    split = args.world if args.world in THINGS_LIGHTING else "train"  # a things world is its own split
    if not (root / split).is_dir() or not any((root / split).glob("video_*/done.json")):
        print(f"train: rendering {args.videos} training videos into {root}/{split} (resumable)")
    generate(
        root,
        split,
        videos=args.videos,
        frames=2 if split != "train" else args.frames,
        size=parse_size(args.size or ("448x320" if split != "train" else "320x96")),
        progress=not args.no_progress,
        furniture=not args.no_furniture,
        overwrite=args.overwrite,
    )
    videos = list(open_dataset(root, split))
    m = train(videos, args.out, model_cfg, cfg, init=args.init, device=args.device, progress=not args.no_progress)
    if m:
        print(f"train: step {m['step']}: loss {m['loss']:.3f}, EPE {m['epe']:.3f} px; weights in {args.out}/final.pt")
    else:  # resumed from a checkpoint that had every step: nothing was trained
        print(f"train: {args.out}/last.pt already has all {args.steps} steps; weights in {args.out}/final.pt")
    return 0


IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".webp")


def _frames_of(arg: str, flag: str) -> list:
    """The image files a folder holds (sorted by name), or those a glob names."""
    import glob
    from pathlib import Path

    from .errors import InvalidValueError

    p = Path(arg)
    files = (
        sorted(x for x in p.iterdir() if x.suffix.lower() in IMAGE_EXTENSIONS)
        if p.is_dir()
        else sorted(Path(x) for x in glob.glob(arg))
    )
    if not files:
        raise InvalidValueError(f"{flag}: {arg!r} names no image files (a folder of images, or a glob)")
    return files


def _shape_text(img) -> str:
    h, w = img.shape[:2]
    return f"{w}x{h} {'gray' if img.ndim == 2 else 'RGB'}"


def _sequence(args, read, files):
    """(name, left, right) of each frame of --left/--right (``files``: their lists; alternating
    exposures) or --video, and the frame count (None where the video does not say)."""
    from .errors import InvalidValueError, ShapeError

    if args.video is not None:
        import cv2

        cap = cv2.VideoCapture(args.video)
        if not cap.isOpened():
            raise InvalidValueError(f"video: OpenCV cannot open {args.video!r}")
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None

        def frames():
            t = 0
            try:
                while True:
                    ok, img = cap.read()
                    if not ok:
                        break
                    if img.shape[1] % 2:
                        raise InvalidValueError(f"video: a side-by-side frame needs an even width, got {img.shape[1]}")
                    rgb = img[..., ::-1]
                    half = rgb.shape[1] // 2
                    yield f"frame_{t:06d}", rgb[:, :half].copy(), rgb[:, half:].copy()
                    t += 1
            finally:
                cap.release()

        return frames(), n
    lefts, rights = files

    def frames():
        first = None  # (path, image) of the first left frame: every frame must match it
        for a, b in zip(lefts, rights):
            left, right = read(a), read(b)
            first = first or (a, left)
            for flag, path, img in (("left", a, left), ("right", b, right)):
                if img.shape != first[1].shape:
                    raise ShapeError(
                        f"{flag}: {str(path)!r} is {_shape_text(img)}, expected {_shape_text(first[1])} like "
                        f"{str(first[0])!r} (every frame of a sequence has one size and colour)"
                    )
            yield a.stem, left, right

    return frames(), len(lefts)


def _sequence_files(args):
    """The --left and --right frame lists (as many of each), or None for --video."""
    from .errors import InvalidValueError

    if args.video is not None:
        return None
    lefts, rights = _frames_of(args.left, "left"), _frames_of(args.right, "right")
    if len(lefts) != len(rights):
        raise InvalidValueError(f"right: expected as many frames as --left ({len(lefts)}), got {len(rights)}")
    return lefts, rights


def _depth_outputs(args, files, total):
    """Every output checked before the network runs, as ``outputs.plan`` (returned): a folder that
    exists, a known extension, a calibration for a point cloud, an image format matplotlib can
    write; no input and no earlier file replaced (without --overwrite), no two frames on one name.
    ``files``: the sequence's (lefts, rights) frame lists, ``total`` its frame count (a video's may
    be unknown: None)."""
    from pathlib import Path

    from . import outputs
    from .depthio import OUTPUTS
    from .errors import InvalidValueError

    inputs = [args.calib, args.weights, args.left1, args.right1, args.left2, args.right2, args.video]
    if args.sequence:
        out = outputs.folder(args.out_dir, "out", must_exist=True)
        if not args.formats:
            raise InvalidValueError(
                f"formats: expected at least one of {sorted(SEQUENCE_FORMATS)}, got {args.formats_given!r}"
            )
        for f in args.formats:
            if f not in SEQUENCE_FORMATS:
                raise InvalidValueError(f"formats: expected some of {sorted(SEQUENCE_FORMATS)}, got {f!r}")
        if "ply" in args.formats and args.calib is None:
            raise InvalidValueError("formats: ply needs a calibration (--calib)")
        if args.vis is not None:
            raise InvalidValueError("vis: one pair's picture; a sequence draws one per frame with --formats vis")
        # Frame t's outputs are made from frames (t, t + 1): every frame but the last names some.
        if files is None:
            sources = [(f"frame_{t:06d}", f"video frame {t}") for t in range(max((total or 0) - 1, 0))]
            folders = {}
        else:
            lefts, rights = files
            sources = [(a.stem, repr(str(a))) for a in lefts[:-1]]
            folders = {p.parent: "--left" for p in lefts}
            folders.update({p.parent: "--right" for p in rights if p.parent not in folders})
            inputs += lefts + rights
        targets = [
            outputs.Target(out / f"{stem}{SEQUENCE_FORMATS[f]}", src) for stem, src in sources for f in args.formats
        ]
        return outputs.plan(targets, inputs, folders, overwrite=args.overwrite)
    for path in args.out_files:
        ext = Path(path).suffix.lower()
        if ext not in OUTPUTS:
            raise InvalidValueError(f"out: {path!r}: expected one of {sorted(OUTPUTS)}")
        if ext == ".ply" and args.calib is None:
            raise InvalidValueError(f"out: {path!r}: a point cloud needs a calibration (--calib)")
    targets = [outputs.Target(Path(p), f"--out {p!r}") for p in args.out_files]
    if args.vis is not None:
        from .data.viz import check_figure_path

        check_figure_path("vis", args.vis)
        targets.append(outputs.Target(Path(args.vis), f"--vis {args.vis!r}"))
    return outputs.plan(targets, inputs, overwrite=args.overwrite)


# A sequence's outputs: one file per frame in --out, named after its left image.
SEQUENCE_FORMATS = {"pfm": ".pfm", "png": ".png", "npy": ".npy", "ply": ".ply", "vis": "_vis.png"}


def _vis_range(text):
    from .errors import InvalidValueError

    if text is None:
        return None
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise InvalidValueError(f"--vis-range: expected MIN,MAX, got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise InvalidValueError(f"--vis-range: expected finite MIN < MAX, got {text!r}")
    return lo, hi


# The options only the network reads: given with --method sgm (away from their parser defaults, which
# each command records as ``network_defaults``) they are an error, not silently ignored.
_NETWORK_ONLY = ("iters", "weights", "runtime", "precision", "device", "config")


def _record_network_defaults(p: argparse.ArgumentParser) -> None:
    p.set_defaults(network_defaults={k: p.get_default(k) for k in _NETWORK_ONLY if p.get_default(k) is not None})


def _method_model(args: argparse.Namespace):
    """(the depth method of ``args.method``, its name): DualExposureSGM, or the network with its
    options; a network-only option given with --method sgm is a named error."""
    from .errors import InvalidValueError

    if args.method in ("sgm", "refine"):
        # method refine reads --weights as the refinement's checkpoint (default: the shipped one).
        net_only = [k for k in _NETWORK_ONLY if not (args.method == "refine" and k == "weights")]
        defaults = getattr(args, "network_defaults", {})
        given = [f"--{k.replace('_', '-')}" for k in net_only if getattr(args, k, None) != defaults.get(k)]
        given += [f"--{k.replace('_', '-')}" for k in _fusion_switches(args)] if hasattr(args, "fusion") else []
        if getattr(args, "preset", None):
            given.append("--preset")
        if given:
            raise InvalidValueError(
                f"method: {', '.join(given)} configure the network; with --method {args.method} leave them out "
                "(or pass --method network)"
            )
        from .stereo import DualExposureSGM

        sgm = DualExposureSGM(max_disp=args.max_disp) if getattr(args, "max_disp", None) else DualExposureSGM()
        if args.method == "sgm":
            return sgm, "sgm"
        from .stereo.refine import RefinedSGM

        try:
            return RefinedSGM.from_pretrained(getattr(args, "weights", None), sgm=sgm), "refine"
        except NotImplementedError as e:  # no refinement ships: say so as a usage error, with the way out
            raise InvalidValueError(f"method: refine: {e} (--weights)") from None
    from .stereo import DualExposureStereo

    kw = dict(weights=args.weights, device=args.device, precision=args.precision)
    if hasattr(args, "runtime"):
        kw.update(preset=args.preset, max_disp=args.max_disp, runtime=args.runtime, **_fusion_switches(args))
    model = DualExposureStereo.from_pretrained(args.config, **kw)
    return model, model.cfg.name


def _depth(args: argparse.Namespace) -> int:
    import numpy as np

    from .depthio import read_calib, read_image, save_picture, write_disparity
    from .errors import InvalidValueError
    from .stereo import DualExposureStereo

    pair = args.left1 is not None or args.right1 is not None
    seq = args.left is not None or args.right is not None
    modes = [pair, seq, args.video is not None]
    if sum(modes) != 1:
        raise InvalidValueError(
            "depth: give one input: --left1/--right1 [--left2/--right2] (one pair), --left/--right (folders or "
            "globs of frames at alternating exposures) or --video (a side-by-side stereo video)"
        )
    if pair and (args.left1 is None or args.right1 is None):
        raise InvalidValueError("right1: --left1 and --right1 are both needed")
    if seq and (args.left is None or args.right is None):
        raise InvalidValueError("right: --left and --right are both needed")
    if (args.left2 is None) != (args.right2 is None):
        raise InvalidValueError("right2: --left2 and --right2 go together")
    if not pair and (args.left2 or args.ev1 is not None or args.ev2 is not None):
        raise InvalidValueError("left2: --left2/--right2 and --ev1/--ev2 are for one pair (--left1 ...)")
    args.sequence = not pair
    args.out_files = args.out or ["disparity.pfm"]
    args.out_dir = (args.out or ["depth_out"])[0]
    if args.sequence and len(args.out or []) > 1:
        raise InvalidValueError("out: a sequence writes into one folder (--out DIR); --formats picks the files")
    args.formats_given = "pfm,vis" if args.formats is None else args.formats
    # A format named twice is written once.
    args.formats = list(dict.fromkeys(f.strip() for f in args.formats_given.split(",") if f.strip()))
    vis_range = _vis_range(args.vis_range)

    def read(p):
        return None if p is None else read_image(p, args.bits)

    files = _sequence_files(args) if args.sequence else None
    frames, total = _sequence(args, read, files) if args.sequence else (None, None)
    plan = _depth_outputs(args, files, total)
    calib = read_calib(args.calib) if args.calib else None
    model, name = _method_model(args)
    kw = {"iters": args.iters} if args.method == "network" else {}
    log = logging.getLogger("dualexpo")
    if not args.sequence:
        imgs = [read(p) for p in (args.left1, args.right1, args.left2, args.right2)]
        log.info("running %s on a %dx%d pair", name, imgs[0].shape[1], imgs[0].shape[0])
        disp = model(*imgs, ev1=args.ev1, ev2=args.ev2, **kw)
        if imgs[2] is not None and args.ev1 is None:  # after the call, which checked the images
            ratio = DualExposureStereo._ratio(imgs[0], imgs[2], None, None)
            print(f"exposures: frame 2 / frame 1 = {ratio:.3f} (2^{math.log2(ratio):+.2f}), estimated from the images")
        with plan.writing():
            for path in args.out_files:
                plan.write(path, lambda p: write_disparity(p, disp, imgs[0], calib))
            if args.vis:
                plan.write(args.vis, lambda p: save_picture(p, disp, calib, vis_range, title=f"dualexpo {name}"))
        if calib is not None:
            from .depthio import depth_m

            z = depth_m(disp, calib)
            unit = f"{float(np.nanmedian(z)):.3f} m median depth" if np.isfinite(z).any() else "no finite depth"
        else:
            unit = f"{float(np.median(disp)):.2f} px median"
        print(f"disparity {disp.shape[1]}x{disp.shape[0]}: {unit} -> {', '.join(args.out_files)}")
        return 0
    from collections import deque
    from pathlib import Path

    out = Path(args.out_dir)
    if plan.replaced:
        # --overwrite replaces only the names this run writes: say what else of an earlier run stays.
        ours = {p.name for p in plan.paths}
        ends = tuple(SEQUENCE_FORMATS[f] for f in args.formats)
        others = sorted(p.name for p in out.iterdir() if p.name.endswith(ends) and p.name not in ours)
        if others:
            log.warning(
                "out: %s and %d other files in %s are not written by this run: left as they were",
                others[0],
                len(others) - 1,
                out,
            )
    recent = deque(maxlen=2)  # (name, left image) of frames t-1 and t

    def stream():
        for name, left, right in frames:
            recent.append((name, left))
            yield left, right, None

    it = model.video(stream(), **kw)
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=None if total is None else max(total - 1, 0), desc="depth", unit="pair")
    n = 0
    with plan.writing():
        for disp in it:
            name, left = recent[0]  # the disparity of frame t-1, from frames (t-1, t); its left image colours a PLY
            for f in args.formats:
                target = out / f"{name}{SEQUENCE_FORMATS[f]}"
                if f == "vis":
                    plan.write(target, lambda p: save_picture(p, disp, calib, vis_range, title=name))
                else:
                    plan.write(target, lambda p: write_disparity(p, disp, left, calib))
            n += 1
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    if n == 0:
        raise InvalidValueError("depth: a sequence needs at least 2 frames (each disparity uses frames t and t + 1)")
    print(f"{n} disparities ({', '.join(args.formats)}) -> {out}/")
    return 0


def _score(args: argparse.Namespace) -> int:
    from pathlib import Path

    from . import outputs
    from .data.io import write_json
    from .evaluation.score import METRICS, find_layout, samples, score

    out = outputs.folder(args.out, "out")
    root, layout = Path(args.gt), args.layout
    if root.is_dir() and layout == "auto":
        layout = find_layout(root)  # its named error before anything else
    items = samples(root, layout, args.gt_scale) if root.is_dir() else []
    # score.json, and the model's disparities in pred/ (one per image, named after it).
    targets = [outputs.Target(out / "score.json", "the scores")]
    if args.pred is None:
        targets += [outputs.Target(out / "pred" / f"{s['name']}.pfm", f"image {s['name']!r}") for s in items]
    inputs = [args.weights] + [s[k] for s in items for k in ("left", "right")]
    plan = outputs.plan(targets, inputs, overwrite=args.overwrite, make_folders=True)
    model, save, name = None, None, None
    if args.pred is None:
        model, name = _method_model(args)
        save = out / "pred"
    with plan.writing():
        res = score(
            args.gt,
            args.pred,
            layout,
            args.gt_scale,
            model=model,
            sgbm=args.sgbm,
            save_pred=save,
            progress=not args.no_progress,
        )
        plan.write(out / "score.json", lambda p: write_json(p, res))
    head = ["image"] + [f"{m} {k}" for m in res["methods"] for k in METRICS]
    lines = ["  ".join(f"{h:>14}" for h in head)]
    for image, row in list(res["per_image"].items()) + [("mean", res["mean"])]:
        lines.append(
            "  ".join([f"{image[:14]:>14}"] + [f"{row[m][k]:>14.3f}" for m in res["methods"] for k in METRICS])
        )
    print("\n".join(lines))
    what = "the predictions in " + str(args.pred) if args.pred else f"{name} (saved in {save})"
    print(f"{res['images']} {res['layout']} images, {what}; EPE px, bad-n and D1 % -> {out / 'score.json'}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from . import outputs
    from .data.dataset import parse_size
    from .errors import InvalidValueError
    from .stereo import DualExposureStereo
    from .stereo.export import export_onnx

    if Path(args.out).suffix.lower() != ".onnx":
        raise InvalidValueError(f"out: expected a .onnx file name, got {args.out!r}")
    if args.iters is not None and not 1 <= args.iters <= 256:
        raise InvalidValueError(f"--iters: expected 1..256, got {args.iters}")
    plan = outputs.plan([outputs.Target(Path(args.out), "--out")], [args.weights], overwrite=args.overwrite)
    size = parse_size(args.size)
    model = DualExposureStereo.from_pretrained(
        args.config, weights=args.weights, precision="float32", preset=args.preset, **_fusion_switches(args)
    )
    with plan.writing():
        plan.write(args.out, lambda p: export_onnx(model.net, p, size, dual=args.dual, iters=args.iters))
    inputs = "left1 right1 left2 right2 flow_left flow_right ratio" if args.dual else "left right"
    print(f"wrote {args.out}: {model.cfg.name} at {size[0]}x{size[1]}, inputs {inputs} -> disparity")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from .data.dataset import parse_size
    from .evaluation import protocol, run

    changes = {
        k: getattr(args, k)
        for k in ("videos", "frames", "middlebury", "dr_videos", "seed", "warmup", "middlebury_warmup", "fps_seconds")
        if getattr(args, k) is not None
    }
    if args.size:
        changes["size"] = parse_size(args.size)
    if args.no_furniture:
        changes["furniture"] = False
    fusion = tuple(sorted(_fusion_switches(args).items()))
    name = "quick" if args.quick else args.protocol
    if args.method is not None:
        changes["method"] = args.method
    if args.refine_weights is not None:
        changes["refine_weights"] = args.refine_weights
    cfg = protocol(name, split=args.split, preset=args.preset, fusion=fusion, **changes)
    res = run(
        args.out,
        cfg,
        data_dir=args.data,
        engine=args.engine,
        workers=args.workers,
        progress=not args.no_progress,
        overwrite=args.overwrite,
    )
    for c, v in res["table1"].items():
        print(
            f"{c:>11}: MAE {v['mae_px']} px, bad-2 {v['bad2']} %"
            + (f", FPS {v['fps']}" if v.get("fps") else "")
            + (f", depth MAE {v['depth_mae_m']} m" if v.get("depth_mae_m") is not None else "")
        )
    print("ablation: " + ", ".join(f"{k} {v['mae_px']}" for k, v in res["ablation"].items()))
    if res.get("middlebury_unrelit"):
        u = res["middlebury_unrelit"]
        print(f"middlebury unrelit (one exposure, no added light): MAE {u['mae_px']} px; recovery {u['recovery']}")
    for kind, p in (res.get("paired_vs_adec") or {}).items():
        print(
            f"{kind}, minus ADEC + fusion [95%]: "
            + ", ".join(f"{m} {d['mean']:+.4f} [{d['lo']:+.4f}, {d['hi']:+.4f}]" for m, d in p.items())
        )
    print(f"wrote {args.out}/report.md, results.json, traces.json and figures")
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    _setup_logging(args.verbose - args.quiet)
    return _run(args)


def _add_method_argument(p: argparse.ArgumentParser) -> None:
    from .evaluation.runner import METHODS, EvalConfig

    p.add_argument(
        "--method",
        choices=list(METHODS),
        default=EvalConfig.method,
        help="what makes the depth: sgm (dual-exposure SGM, no weights), refine (SGM and the learned refinement; "
        f"--weights: its checkpoint) or network (default: {EvalConfig.method})",
    )


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command (``main`` runs it; the fuzz tests read its options)."""
    from .data.dataset import SPLITS, WORLD_SIZE, WORLDS
    from .evaluation.runner import METHODS, PROTOCOLS, EvalConfig
    from .stereo.config import CONFIGS
    from .stereo.train import TrainConfig

    ap = argparse.ArgumentParser(prog="dualexpo", description="Dual-exposure stereo: ADEC exposure control and more.")
    ap.add_argument("--version", action="version", version=f"dualexpo {__version__}")
    ap.add_argument("-v", "--verbose", action="count", default=0, help="more log lines (-v info, -v -v debug)")
    ap.add_argument("-q", "--quiet", action="count", default=0, help="errors only")
    sub = ap.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="ADEC in closed loop on a built-in HDR scene; writes a plot and a summary")
    d.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    d.add_argument("--frames", type=int, default=200, help="frames to run (default: 200)")
    _add_method_argument(d)
    d.add_argument(
        "--scene",
        default=None,
        help="'memorial' (shared/data), 'generated', or a .hdr/.exr/.pfm/.npy radiance file "
        "(default: memorial where present, else generated)",
    )
    d.add_argument("--camera", choices=["physical", "paper"], default="physical", help="image-formation recipe")
    d.add_argument(
        "--seed", type=_int_at_least(0), default=0, help="seed of the noise and the generated scene (default 0)"
    )
    d.add_argument("--no-progress", action="store_true", help="no progress bar")
    d.add_argument("--no-depth", action="store_true", help="the exposure control only, without the stereo network")
    d.set_defaults(func=_demo)
    ds = sub.add_parser("dataset", help="synthetic HDR stereo videos with ground truth")
    dsub = ds.add_subparsers(dest="dataset_cmd", required=True)
    g = dsub.add_parser("generate", help="render a split (resumable; finished videos are skipped)")
    g.add_argument(
        "--split",
        choices=[*SPLITS, "middlebury"],
        default="train",
        help="train / test: the driving videos; things: the FlyingThings-style two-frame scenes that train the "
        "backbone, lit over 10-20 stops (docs/data-format.md); things_moderate: the same scenes under moderate "
        "light (about 4-8 stops); middlebury: the relit Middlebury-based videos",
    )
    g.add_argument(
        "--videos",
        type=int,
        default=None,
        help="videos (default: the paper's 1000 train / 200 test; middlebury: every scene)",
    )
    g.add_argument("--frames", type=int, default=None, help="frames per video (default: 20 train / 100 test)")
    g.add_argument(
        "--size",
        default=None,
        help="WIDTHxHEIGHT (default: the world's: "
        + "; ".join(f"{w} {s[0]}x{s[1]}" for w, s in WORLD_SIZE.items())
        + "; driving is the paper's)",
    )
    g.add_argument("--seed", type=int, default=None, help="split seed (default: 0 train, 1 test)")
    g.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel processes (default: all CPUs; middlebury renders one at a time)",
    )
    g.add_argument("--out", default="data_out", help="output folder; the split goes to OUT/SPLIT (default data_out)")
    g.add_argument(
        "--no-furniture", action="store_true", help="the scenes without street furniture (generator version 2's)"
    )
    g.add_argument(
        "--overwrite",
        action="store_true",
        help=_OVERWRITE,
    )
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.set_defaults(func=_dataset_generate)
    sh = dsub.add_parser("show", help="a contact sheet PNG of one frame: radiance, captures, disparity, flow")
    sh.add_argument("dir", help="a split folder (or a video folder)")
    sh.add_argument("--video", type=int, default=0, help="index of the video in the split (default 0)")
    sh.add_argument("--frame", type=int, default=0, help="index of the frame in the video (default 0)")
    sh.add_argument("--out", default=None, help="picture path, .png/.jpg/.pdf/.svg (default: DIR/show.png)")
    sh.set_defaults(func=_dataset_show)
    dp = sub.add_parser(
        "depth",
        help="disparity (and depth, point clouds) of one dual-exposure pair, a single pair, or a sequence",
        description="Inputs: one pair (--left1 --right1, optionally --left2 --right2 taken at another "
        "exposure), a sequence of frames at alternating exposures (--left DIR|GLOB --right DIR|GLOB), or a "
        "side-by-side stereo video (--video). Outputs by extension: .pfm (float px), .png (KITTI 16-bit: "
        "d x 256), .npy, .ply (a point cloud in metres; needs --calib); --vis draws it with a colour bar.",
    )
    dp.add_argument("--left1", help="left image of frame 1 (8- or 16-bit, RGB or gray)")
    dp.add_argument("--right1", help="right image of frame 1")
    dp.add_argument("--left2", help="left image of frame 2, taken at another exposure (optional)")
    dp.add_argument("--right2", help="right image of frame 2")
    dp.add_argument("--ev1", type=float, default=None, help="exposure of frame 1 (EV); default: estimated")
    dp.add_argument("--ev2", type=float, default=None, help="exposure of frame 2 (EV); give both or neither")
    dp.add_argument("--left", help="sequence: a folder (sorted by name) or a glob of left frames")
    dp.add_argument("--right", help="sequence: the right frames, as many as --left")
    dp.add_argument("--video", help="sequence: a side-by-side stereo video file (left half | right half)")
    dp.add_argument("--calib", help="Middlebury calib.txt, KITTI calib_cam_to_cam.txt or OpenCV YAML/JSON: depth in m")
    dp.add_argument("--bits", type=int, default=None, help="bit depth of 16-bit input (default 16; e.g. 12)")
    _add_method_argument(dp)
    dp.add_argument("--iters", type=int, default=None, help="network: refinement iterations (default: the config's)")
    dp.add_argument(
        "--max-disp",
        type=_int_at_least(1),
        default=None,
        help="disparities searched, px (default: the method's, SGM 128, the network's band 192)",
    )
    dp.add_argument("--config", default="compact", help="network configuration of the weights (default compact)")
    dp.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    dp.add_argument("--device", default=None, help="torch device, e.g. cpu or cuda (default cpu)")
    dp.add_argument(
        "--precision",
        default="auto",
        choices=["float32", "bfloat16", "auto"],
        help="auto (default): bfloat16 where the hardware multiplies it (CPUs with AMX), else float32",
    )
    dp.add_argument(
        "--runtime",
        default="torch",
        choices=["torch", "onnxruntime", "openvino"],
        help="engine: torch (default), or the exported ONNX graph in onnxruntime or openvino (CPU, float32;"
        " exported on first use per size and cached)",
    )
    _add_fusion_arguments(dp)
    dp.add_argument(
        "--out",
        nargs="+",
        default=None,
        help="one pair: the files to write, by extension (.pfm .png .npy .ply; default disparity.pfm); "
        "a sequence: the folder (default depth_out, which must exist; not a folder --left or --right reads)",
    )
    dp.add_argument(
        "--formats",
        default=None,
        help="sequence: what to write per frame, of pfm,png,npy,ply,vis (default pfm,vis)",
    )
    dp.add_argument("--vis", default=None, help="one pair: a picture with a colour bar (.png, .jpg, .pdf, .svg)")
    dp.add_argument("--overwrite", action="store_true", help=_OVERWRITE_FILES)
    dp.add_argument("--vis-range", default=None, help="MIN,MAX of the picture's colour bar (px, or m with --calib)")
    dp.add_argument("--no-progress", action="store_true", help="no progress bar (sequences)")
    dp.set_defaults(func=_depth)
    _record_network_defaults(dp)
    sc = sub.add_parser(
        "score",
        help="EPE, bad-1/2/3 and D1 on your own data with ground truth (Middlebury 2005/2006/2014, KITTI 2015)",
    )
    sc.add_argument("--gt", required=True, help="the dataset folder (Middlebury scene folders, or KITTI's training/)")
    sc.add_argument(
        "--pred", default=None, help="a folder of predictions (<scene>.pfm/.npy/.png); default: run the model"
    )
    sc.add_argument(
        "--layout",
        default="auto",
        choices=["auto", "middlebury2006", "middlebury2014", "kitti2015"],
        help="the folder's layout (default: found from its contents)",
    )
    sc.add_argument(
        "--gt-scale",
        type=float,
        default=3.0,
        help="middlebury2006: disparity = disp1.png value / this (3 for third size, 1 for full size; default 3)",
    )
    sc.add_argument("--sgbm", action="store_true", help="also score OpenCV's StereoSGBM on the same pixels")
    _add_method_argument(sc)
    sc.add_argument("--config", default="compact", help="network configuration (without --pred)")
    sc.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    sc.add_argument("--device", default=None, help="torch device (default cpu)")
    sc.add_argument(
        "--precision",
        default="float32",
        choices=["float32", "bfloat16", "auto"],
        help="network precision (default float32)",
    )
    sc.add_argument("--out", default="score_out", help="output folder: score.json, and pred/ when the model runs")
    sc.add_argument("--overwrite", action="store_true", help=_OVERWRITE_FILES)
    sc.add_argument("--no-progress", action="store_true", help="no progress bar")
    sc.set_defaults(func=_score)
    _record_network_defaults(sc)
    ex = sub.add_parser("export", help="the stereo network as an ONNX graph (for ONNX Runtime, OpenVINO, TensorRT)")
    ex.add_argument("--config", default="compact", help="network configuration (default compact)")
    ex.add_argument("--weights", default=None, help="a checkpoint instead of the shipped weights")
    ex.add_argument("--size", default="640x384", help="WIDTHxHEIGHT of the images the graph takes (default 640x384)")
    ex.add_argument("--dual", action="store_true", help="the two-exposure graph (flows and ratio as inputs)")
    ex.add_argument(
        "--iters", type=int, default=None, help="refinement iterations in the graph (default: the config's)"
    )
    _add_fusion_arguments(ex)
    ex.add_argument("--out", default="dualexpo.onnx", help="the .onnx file (default dualexpo.onnx)")
    ex.add_argument("--overwrite", action="store_true", help="replace --out if it exists (without it: an error)")
    ex.set_defaults(func=_export)
    tr = sub.add_parser("train", help="train the stereo network (single-exposure, then dual-exposure fine-tuning)")
    tr.add_argument(
        "--config", default="compact", choices=sorted(CONFIGS), help="network configuration (default compact)"
    )
    tr.add_argument("--data", default="train_data", help="dataset root (its train split is rendered if missing)")
    tr.add_argument(
        "--world",
        default="driving",
        choices=list(WORLDS),
        help="what to train on: the driving videos (split train), the FlyingThings-style scenes (split things; "
        "--frames is 2 there) or the same scenes under moderate light (split things_moderate)",
    )
    tr.add_argument(
        "--no-furniture",
        action="store_true",
        help="render the training videos without street furniture (generator version 2's scenes)",
    )
    tr.add_argument(
        "--overwrite",
        action="store_true",
        help=_OVERWRITE,
    )
    tr.add_argument(
        "--videos", type=_int_at_least(1), default=60, help="training videos (scenes) to render and use (default 60)"
    )
    tr.add_argument(
        "--frames", type=_int_at_least(1), default=8, help="frames per driving video (default 8; things: 2)"
    )
    tr.add_argument(
        "--size", default=None, help="WIDTHxHEIGHT of the training videos (default: 320x96; things: 448x320)"
    )
    tr.add_argument("--init", default=None, help="weights to start from (the single stage's final.pt)")
    tr.add_argument(
        "--out", default="train_out", help="output folder: last.pt, final.pt, log.jsonl (default train_out)"
    )
    tr.add_argument("--device", default=None, help="torch device (default: cuda where present, else cpu)")
    _add_dataclass_arguments(tr, TrainConfig)
    _add_fusion_arguments(tr, ablations=False)  # training's default: the paper's form (--preset shipped: the shipped)
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")
    tr.set_defaults(func=_train)
    ev = sub.add_parser(
        "eval", help="the paper's tables and figures: every controller in closed loop, ablations, DR sweep"
    )
    ev.add_argument(
        "--split", default="test", choices=["test", "train"], help="synthetic split (default: test, seed 1)"
    )
    ev.add_argument("--out", default="eval_out", help="output folder (report.md, results.json, figures, cache/)")
    ev.add_argument(
        "--protocol",
        default="full",
        choices=sorted(PROTOCOLS),
        help="quick (minutes), acceptance (ADEC + fusion against single, ablations and SGBM, renders and "
        "Middlebury), middlebury, or full (the paper's test split; default)",
    )
    ev.add_argument("--quick", action="store_true", help="the same as --protocol quick")
    ev.add_argument(
        "--method",
        choices=list(METHODS),
        default=None,
        help="what makes the depth: sgm (dual-exposure SGM), refine (SGM and the learned refinement, "
        f"--refine-weights) or network (default: {EvalConfig.method})",
    )
    ev.add_argument(
        "--refine-weights", default=None, help="--method refine: the refinement's checkpoint (default: the shipped one)"
    )
    ev.add_argument("--videos", type=int, default=None, help="synthetic test videos (default: the protocol's)")
    ev.add_argument("--frames", type=int, default=None, help="frames per video (default: the protocol's)")
    ev.add_argument("--size", default=None, help="WIDTHxHEIGHT of the synthetic videos")
    ev.add_argument("--seed", type=int, default=None, help="split seed (default: the split's, 1 for test)")
    ev.add_argument("--middlebury", type=int, default=None, help="Middlebury-based scenes (0: none; skipped if absent)")
    ev.add_argument("--dr-videos", type=int, default=None, help="videos in the DR-expansion sweep")
    ev.add_argument("--data", default=None, help="where the split is rendered (default: OUT/data)")
    ev.add_argument(
        "--no-furniture", action="store_true", help="synthetic scenes without street furniture (generator version 2's)"
    )
    ev.add_argument(
        "--overwrite",
        action="store_true",
        help=_OVERWRITE,
    )
    ev.add_argument("--warmup", type=int, default=None, help="first scored frame of the synthetic videos")
    ev.add_argument("--middlebury-warmup", type=int, default=None, help="first scored frame of the Middlebury videos")
    _add_fusion_arguments(ev, ablations=False)
    ev.add_argument(
        "--fps-seconds",
        type=_positive_float,
        default=None,
        help="time per controller in the FPS measurement (default 1)",
    )
    ev.add_argument(
        "--engine",
        choices=["process", "serial", "ray"],
        default="process",
        help="process pool (default), serial, or a Ray cluster (optional extra)",
    )
    ev.add_argument("--workers", type=_int_at_least(1), default=None, help="parallel videos (default: 2)")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.set_defaults(func=_eval)
    cam = sub.add_parser("camera", help="the live stereo camera loop (GenICam through Aravis, or simulated)")
    csub = cam.add_subparsers(dest="camera_cmd", required=True)
    cl = csub.add_parser("list", help="cameras Aravis discovers")
    cl.set_defaults(func=_camera_list)
    cr = csub.add_parser("run", help="drive a stereo pair with an exposure controller, logging every frame")
    cr.add_argument(
        "--backend", choices=["aravis", "sim"], default="aravis", help="GenICam cameras (aravis) or a simulated pair"
    )
    cr.add_argument("--left", help="left camera id (see `dualexpo camera list`)")
    cr.add_argument("--right", help="right camera id")
    cr.add_argument("--video", help="sim: a dataset folder (default: a generated video)")
    cr.add_argument(
        "--controller",
        choices=["adec", "average", "gradient", "neural", "fixed_dual"],
        default="adec",
        help="exposure controller (default adec)",
    )
    cr.add_argument("--frames", type=int, default=100, help="frames to run (default 100)")
    cr.add_argument(
        "--out", default="camera_out", help="output folder: frames.jsonl, run.json, pairs (default camera_out)"
    )
    cr.add_argument(
        "--save-every", type=_int_at_least(0, " (0: none)"), default=10, help="save every k-th pair as PNG (0: none)"
    )
    cr.add_argument("--exposure-ref-ms", type=float, default=5.0, help="the exposure EV 0 means (ms)")
    cr.add_argument("--shutter-max-ms", type=float, default=1000 / 30, help="longest shutter before gain (ms)")
    cr.add_argument("--timeout", type=float, default=2.0, help="seconds to wait for a frame")
    cr.add_argument("--seed", type=_int_at_least(0), default=0, help="sim: seed of the capture noise (default 0)")
    cr.add_argument(
        "--overwrite", action="store_true", help="replace an earlier run's log and pairs in --out (default: refuse)"
    )
    cr.add_argument("--no-progress", action="store_true", help="no progress bar")
    cr.set_defaults(func=_camera_run)
    return ap


# Exit codes, the same for every command: 0 done; 1 it ran and failed (a data file, a camera, the
# disk, memory); 2 it was used wrongly (argparse's own usage errors, and an argument value that a
# named error refuses).
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


# What a RuntimeError (torch's allocators) or cv2.error says when it could not allocate memory.
_NO_MEMORY = re.compile(
    r"out of memory|(cannot|can't|could not|couldn't|failed to|unable to|tried to) allocate|"
    r"insufficient memory|not enough memory",
    re.IGNORECASE,
)


def _memory_error(e: BaseException) -> bool:
    """Whether ``e`` says memory ran out: MemoryError, torch's OutOfMemoryError (found by name, so
    that torch is not imported for it), or a RuntimeError / cv2.error whose message says so."""
    if isinstance(e, MemoryError) or any(c.__name__ == "OutOfMemoryError" for c in type(e).__mro__):
        return True
    return (isinstance(e, RuntimeError) or type(e).__module__ == "cv2") and bool(_NO_MEMORY.search(str(e)))


def _one_line(text: str, limit: int = 400) -> str:
    line = "; ".join(x.strip() for x in str(text).splitlines() if x.strip())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _run(args: argparse.Namespace) -> int:
    """The one error boundary of the CLI: an error dualexpo names (exit 2 for a wrong use, 1 for a
    damaged file or a camera), an OSError (the disk: no space, read-only, no permission, a quota; exit
    1, the file and the system's reason) or memory running out (exit 1) is one line on stderr, never a
    traceback (``-v -v`` shows the traceback too). Anything else is a bug, and raised."""
    from .data.io import DataFormatError
    from .errors import DTypeError, DualExpoError, InvalidValueError, ShapeError
    from .outputs import os_error_text

    log = logging.getLogger("dualexpo")
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"dualexpo {args.cmd}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if isinstance(e, (DataFormatError, DualExpoError)):
            usage = isinstance(e, (InvalidValueError, ShapeError, DTypeError)) and not isinstance(e, DataFormatError)
            what = str(e)
        elif isinstance(e, OSError):
            usage, what = False, os_error_text(e)
        elif _memory_error(e):
            usage, what = False, "cannot allocate memory" + (f": {e}" if str(e) else "")
        else:
            raise
        log.debug("traceback", exc_info=True)
        print(f"dualexpo {args.cmd}: error: {_one_line(what)}", file=sys.stderr)
        return EXIT_USAGE if usage else EXIT_FAILED


def _setup_logging(level: int) -> None:
    """-q / -v: dualexpo's log (warnings by default, info with -v, debug with -v -v) and OpenCV's own
    (errors only unless -v -v), which otherwise prints its warnings past ours."""
    logging.basicConfig(
        level=logging.WARNING - 10 * max(-1, min(level, 2)),
        format="dualexpo: %(levelname)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        import cv2
    except ImportError:
        return
    logs = getattr(getattr(cv2, "utils", None), "logging", None)
    if logs is not None and hasattr(logs, "setLogLevel"):  # OpenCV 4.5+ and 5
        logs.setLogLevel(logs.LOG_LEVEL_INFO if level >= 2 else logs.LOG_LEVEL_ERROR)
    elif hasattr(cv2, "setLogLevel"):  # older builds: 2 errors, 4 info
        cv2.setLogLevel(4 if level >= 2 else 2)


if __name__ == "__main__":
    sys.exit(main())
