"""The one door between the app and the models: :class:`Studio`.

It returns dataclasses and numpy arrays (never tensors or Qt objects):

* :class:`Structure` — something to show: a hierarchy, its part meshes when they exist, its root
  code when it has been encoded, where it came from;
* :meth:`Studio.structure_of` / :meth:`encode` — a data-set shape with its code;
* :meth:`decode`, :meth:`interpolate`, :meth:`sample` — structures from codes;
* :meth:`import_file` — a segmented mesh or JSON box layout → fitted boxes → inferred
  hierarchy → code;
* :meth:`load_geometry` / :meth:`with_geometry` — part meshes synthesised for any structure
  (§6, :mod:`core.partgeom`).

The generative model behind :meth:`sample` is whatever the checkpoint holds: the VAE prior, or
a generator of the adversarial stage, which samples through its f_l.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .dataset import Shape
from .errors import GrassError, HierarchyError, ModelNotReadyError  # noqa: F401 (re-exported)
from .hierarchy import Hierarchy
from .structure_view import StructureView, structure_view


def _code_error():
    from .model.grassae import CodeError

    return CodeError


@dataclass(eq=False)
class Structure:
    """A structure the app can show.

    source: "dataset", "imported", "sample" or "decoded"; meshes: part meshes (trimesh) in part
    order, None when there is no part geometry (decoded structures); parts: (P, 12) flat boxes;
    code: the root code (n,) — the latent mean for encoded shapes (``code_fitted``: refined to fit
    the shape, as imports are), the sampled or decoded code otherwise."""

    name: str
    hierarchy: Hierarchy
    source: str
    code: np.ndarray | None = None
    meshes: list | None = None
    parts: np.ndarray | None = None
    labels: list[str] | None = None
    category: str | None = None
    subclass: str | None = None
    index: int | None = None  # the data-set index, for data-set shapes
    note: str = ""  # why there are no meshes, when that is not obvious
    code_fitted: bool = False  # the code was fitted to the structure (Studio.refined_codes), not just encoded
    scale: float = 1.0  # an import in another unit: the factor it was scaled by to the model's size
    synthesized: bool = False  # its meshes were synthesised by the part geometry networks (§6)
    _view: StructureView | None = field(default=None, repr=False)

    @property
    def view(self) -> StructureView:
        """The expanded boxes with provenance (computed once)."""
        if self._view is None:
            self._view = structure_view(self.hierarchy, self.parts)
        return self._view

    @property
    def has_geometry(self) -> bool:
        return self.meshes is not None

    def export_meshes(self, boxes: bool = False) -> tuple[list, list[str]]:
        """What a mesh file of this structure holds: its part meshes, or its (expanded) boxes as
        meshes when it has none or ``boxes`` is set, each with a unique node name — the part's
        label (``seat_0``, ``leg_3``, …; a box takes its part's) where labels are known."""
        from .export import boxes_as_meshes, part_names

        if boxes or not self.has_geometry:
            v = self.view
            meshes, labels = boxes_as_meshes(v.boxes), None
            bp = v.box_part
            if self.labels and len(bp) == len(meshes) and len(bp) and (bp >= 0).all() and bp.max() < len(self.labels):
                labels = [self.labels[int(p)] for p in bp]
            return meshes, part_names(len(meshes), labels)
        labels = self.labels if self.labels and len(self.labels) == len(self.meshes) else None
        return self.meshes, part_names(len(self.meshes), labels)


def shape_structure(shape: Shape, index: int | None = None, meshes: bool = True,
                    hierarchy: Hierarchy | None = None) -> Structure:
    """A data-set shape as a Structure without a code: its primary hierarchy (or ``hierarchy``,
    e.g. one inferred for a shape stored as flat parts alone), and its part meshes when the shape
    can rebuild them (procedural shapes)."""
    hierarchy = shape.hierarchy if hierarchy is None else hierarchy
    if hierarchy is None:
        raise HierarchyError(f"{shape.name} has no hierarchy to show or encode")
    m, note = None, "the data set stores no part meshes"
    if meshes and shape.metadata.get("generator"):
        from .procedural.dataset import shape_meshes

        try:
            m, note = shape_meshes(shape), ""
        except GrassError as e:  # e.g. made by another generator version: show its boxes
            note = str(e)
    return Structure(shape.name, hierarchy, "dataset", meshes=m, parts=shape.parts,
                     labels=shape.labels, category=shape.category, subclass=shape.subclass, index=index,
                     note=note)


class _FairLock:
    """A lock taken in the order it was asked for. A worker that steps in a loop — release, take
    again — would otherwise keep a waiting thread out for many of its steps (a plain lock goes to
    whichever thread runs first, and the worker already holds the interpreter): the GUI thread's
    encode of an end point waited up to half a second behind a code fit. With tickets it waits
    for one step."""

    def __init__(self):
        self._cond = threading.Condition(threading.Lock())
        self._next = 0  # the ticket the next caller draws
        self._serving = 0  # the ticket that holds the lock
        self._abandoned: set[int] = set()  # tickets whose callers stopped waiting (an exception)

    def acquire(self) -> None:
        with self._cond:
            ticket = self._next
            self._next += 1
            try:
                while ticket != self._serving:
                    self._cond.wait()
            except BaseException:  # (an interrupt while waiting): the ticket must not block the queue
                if ticket == self._serving:
                    self._serving += 1
                else:
                    self._abandoned.add(ticket)
                self._advance()
                raise

    def release(self) -> None:
        with self._cond:
            self._serving += 1
            self._advance()

    def locked(self) -> bool:
        with self._cond:
            return self._next > self._serving

    def _advance(self) -> None:
        while self._serving in self._abandoned:
            self._abandoned.discard(self._serving)
            self._serving += 1
        self._cond.notify_all()

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


class _StepLocked:
    """The model seen through its lock: each method call (one batched step) holds the lock for
    itself alone; attributes read through."""

    def __init__(self, model, lock: "_FairLock"):
        self._model, self._lock = model, lock

    def __getattr__(self, name):
        attr = getattr(self._model, name)
        if not callable(attr):
            return attr
        lock = self._lock

        def locked(*args, **kwargs):
            with lock:
                return attr(*args, **kwargs)

        return locked


class Studio:
    """A loaded autoencoder and the operations the app needs. Thread-safe: model calls are
    serialised by a lock, so workers and the GUI thread may share one Studio."""

    #: gradient steps that fit an imported shape's code to its parts (see core.model.refine)
    REFINE_STEPS = 100

    def __init__(self, model, path: str | Path | None = None, loss_weights=None, digest: str | None = None):
        self.model = model
        self.path = None if path is None else Path(path)
        self.loss_weights = loss_weights  # the checkpoint's training loss weights (box-error form)
        #: the content digest of the checkpoint as loaded (caches key the model by it, so a file
        #: replaced on disk while the app runs does not file this model's results under the new one)
        self.digest = digest
        self._lock = _FairLock()  # model calls, one at a time, in the order they came
        self.geometry = None  # the part geometry networks (load_geometry), None until loaded
        self.geometry_path: Path | None = None
        self.geometry_error: str | None = None  # why none is loaded, when loading one failed

    @classmethod
    def load(cls, path: str | Path | None = None) -> "Studio":
        """Load a checkpoint (default: the shipped ``assets/ae.pt``); CheckpointError if it is
        missing or does not match the model."""
        from .assets import DEFAULT_MODEL
        from .model.train import load_model

        from .digest import file_digest

        p = Path(path) if path is not None else DEFAULT_MODEL
        model, cfg = load_model(p)
        return cls(model, p, cfg.loss, file_digest(p))

    @property
    def feature_size(self) -> int:
        return self.model.n

    # --- encoding ----------------------------------------------------------------------------
    def encode(self, hierarchies: list[Hierarchy]) -> np.ndarray:
        """Root codes (B, n): the latent means of the hierarchies, in one batch."""
        from .model.plan import collate, plan_tree

        if not hierarchies:
            return np.zeros((0, self.feature_size), np.float32)
        with self._lock:
            mu, _ = self.model.encode(collate([plan_tree(h, subtrees=False) for h in hierarchies]))
        return mu

    def refined_codes(self, hierarchies: list[Hierarchy], steps: int | None = None,
                      check: Callable[[], None] | None = None) -> np.ndarray:
        """Root codes (B, n) fitted to the hierarchies by a few gradient steps from their latent
        means (networks fixed; :func:`core.model.refine.refine_codes`): their free decodes come
        nearer the shapes than the means'. Tens to hundreds of milliseconds per shape: call from a
        worker. The model is locked for one step at a time, so the GUI thread's decodes wait for
        a step (milliseconds), not for the fit; ``check()`` before every step may raise to stop."""
        from .model.refine import RefineSettings, refine_codes

        if not hierarchies:
            return np.zeros((0, self.feature_size), np.float32)
        if steps is not None and not (isinstance(steps, (int, np.integer)) and 0 <= steps <= 100_000):
            raise GrassError(f"refinement steps must be a whole number from 0 to 100000, got {steps!r}")
        settings = RefineSettings(steps=self.REFINE_STEPS if steps is None else int(steps))
        return refine_codes(self.model, hierarchies, settings, self.loss_weights, lock=self._lock, check=check)

    def structure_of(self, shape: Shape, index: int | None = None, meshes: bool = True,
                     encode: bool = True) -> Structure:
        """A data-set shape as a Structure (see :func:`shape_structure`), with its root code."""
        s = shape_structure(shape, index=index, meshes=meshes)
        if encode:
            s.code = self.encode([shape.hierarchy])[0]
        return s

    # --- decoding ----------------------------------------------------------------------------
    CHUNK = 16  # codes per locked decode: a long batch never holds the model for long

    def decode(self, codes: np.ndarray, names: list[str] | None = None, source: str = "decoded") -> list[Structure]:
        """Free-decode codes (B, n) (or one (n,)) into structures; CodeError for bad codes.
        Large batches decode in chunks, releasing the model between them, so that the GUI
        thread's live decodes (the slider) never wait long behind a worker's batch."""
        try:
            raw = np.asarray(codes)
            if raw.dtype.kind not in "fiu":
                raise ValueError(f"numbers expected, got {raw.dtype}")
            codes = raw.astype(np.float32)
        except (TypeError, ValueError) as e:  # ragged, text, complex
            raise _code_error()(f"codes must be an array of real numbers ({e})") from None
        if codes.ndim == 1:
            codes = codes[None]
        if codes.ndim != 2 or codes.shape[1] != self.feature_size:
            raise _code_error()(f"codes must have shape (B, {self.feature_size}), got {codes.shape}")
        if names is not None and len(names) != len(codes):
            raise GrassError(f"{len(names)} names for {len(codes)} codes")
        hs = []
        for i in range(0, len(codes), self.CHUNK):
            with self._lock:
                hs += self.model.decode(codes[i:i + self.CHUNK])
        names = names or [f"{source} {i}" for i in range(len(hs))]
        return [Structure(n, h, source, code=c.copy()) for n, h, c in zip(names, hs, codes)]

    def interpolate(self, za: np.ndarray, zb: np.ndarray, ts) -> list[Structure]:
        """Structures decoded from (1 − t)·z_A + t·z_B for each t (one batch)."""
        try:
            ts = np.atleast_1d(np.asarray(ts, np.float64))
        except (TypeError, ValueError):
            raise GrassError(f"interpolation steps must be numbers, got {ts!r}") from None
        if ts.ndim != 1 or not np.all(np.isfinite(ts)):
            raise GrassError("interpolation steps t must be a list of finite numbers")
        ts = ts.astype(np.float32)
        za, zb = np.asarray(za, np.float32), np.asarray(zb, np.float32)
        n = (self.feature_size,)
        if za.shape != n or zb.shape != n:
            raise _code_error()(f"interpolation end points must be codes of shape {n}, got {za.shape} and {zb.shape} "
                            "(were they encoded by another model?)")
        codes = (1 - ts)[:, None] * za[None] + ts[:, None] * zb[None]
        return self.decode(codes, names=[f"t = {t:.2f}" for t in ts])

    MAX_SAMPLES = 100_000  # per call
    MAX_SPREAD = 1e6  # far beyond any useful spread, and within float32 once drawn

    def sample(self, count: int, seed: int, spread: float = 1.0) -> list[Structure]:
        """``count`` structures drawn from the generative distribution: z ~ N(0, spread² I),
        deterministic in ``seed`` (through a generator's sampler, f_l, when the model has one; each
        structure's code is then the latent code it maps z to)."""
        whole = (int, np.integer)
        if not isinstance(count, whole) or isinstance(count, bool) or not 1 <= count <= self.MAX_SAMPLES:
            raise GrassError(f"sample count must be a whole number from 1 to {self.MAX_SAMPLES}, got {count!r}")
        if not isinstance(seed, whole) or isinstance(seed, bool) or seed < 0:
            raise GrassError(f"the seed must be a whole number ≥ 0, got {seed!r}")
        if not isinstance(spread, (int, float, np.integer, np.floating)) or not np.isfinite(spread) \
                or not 0 <= spread <= self.MAX_SPREAD:
            raise GrassError(f"spread must be a number from 0 to {self.MAX_SPREAD:g}, got {spread!r}")
        rng = np.random.default_rng(int(seed))
        z = (rng.standard_normal((int(count), self.feature_size)) * float(spread)).astype(np.float32)
        if getattr(self.model, "sampler", None) is not None:  # a generator: its f_l maps draws to latent codes
            import torch

            with self._lock, torch.no_grad():
                z = self.model.sample_latent(torch.from_numpy(z)).numpy()
        return self.decode(z, names=[f"sample {seed}:{i}" for i in range(count)], source="sample")

    # --- part geometry (§6) -------------------------------------------------------------------
    def load_geometry(self, path: str | Path | None = None) -> None:
        """Load part geometry networks for this Studio's autoencoder (default: those beside its
        checkpoint, ``X.pt`` → ``X.geometry.pt``, as ``grass train geometry`` writes them; the shipped
        ``assets/ae.geometry.pt`` for the shipped model); GeometryModelError when missing, damaged or
        trained for another one (the Studio keeps what it had, ``geometry_error`` says why)."""
        from .partgeom.network import check_pair, geometry_path, load_geometry

        if path is None and self.path is None:
            raise ModelNotReadyError("this model was not loaded from a checkpoint: name the part geometry "
                                     "checkpoint to load")
        p = Path(path) if path is not None else geometry_path(self.path)
        try:
            net, meta = load_geometry(p)
            check_pair(net, meta, self.model, where=f"{p}: ")
        except GrassError as e:
            self.geometry_error = str(e)
            raise
        self.geometry, self.geometry_path, self.geometry_error = net, p, None

    def with_geometry(self, structures: list[Structure], check: Callable[[], None] | None = None) -> list[Structure]:
        """The structures with part meshes synthesised for every box (copies; the originals are kept).
        Tens of milliseconds per structure: call from a worker. ModelNotReadyError before
        :meth:`load_geometry`."""
        import torch

        from .partgeom.sarf import sarf_features
        from .partgeom.synthesize import synthesize

        net = self.geometry
        if net is None:
            raise ModelNotReadyError("no part geometry model is loaded (Studio.load_geometry; grass train geometry "
                                     "--model CKPT trains one for a checkpoint)")
        out = []
        for k in range(0, len(structures), self.CHUNK):
            chunk = structures[k:k + self.CHUNK]
            hs = [s.hierarchy for s in chunk]
            with self._lock, torch.no_grad():  # the autoencoder only for the SARF (milliseconds); the
                feats = sarf_features(self.model, hs)  # geometry networks and meshing do not hold it
            synth = synthesize(net, None, hs, check=check, features=feats)
            out += [_with_meshes(s, m) for s, m in zip(chunk, synth)]
        return out

    def whole_meshes(self, structures: list[Structure], resolution: int | None = None,
                     check: Callable[[], None] | None = None) -> list:
        """One closed trimesh per structure, its parts' volumes embedded into one global volume and
        meshed, as the paper meshes a shape (:mod:`core.partgeom.volume`; ``resolution``: global cells
        along its longest extent, default :data:`~core.partgeom.volume.RESOLUTION`). A structure with
        part meshes of its own (a procedural data-set shape, an import) is voxelized from them; one
        whose meshes were synthesised, or that has none (decoded, sampled, a GRASS chair), gets the
        part geometry networks' grids (ModelNotReadyError before :meth:`load_geometry`).
        GeometryError where there is nothing to mesh. Up to a few hundred milliseconds per structure:
        call from a worker. ``check()``, called between structures, may raise to stop."""
        from .partgeom.volume import RESOLUTION, whole_mesh

        res = RESOLUTION if resolution is None else resolution
        vols = {}
        synth = [k for k, s in enumerate(structures) if s.meshes is None or s.synthesized]
        if synth:
            import torch

            from .partgeom.sarf import sarf_features
            from .partgeom.synthesize import part_volumes

            net = self.geometry
            if net is None:
                raise ModelNotReadyError("these structures have no part meshes of their own, and no part geometry "
                                         "model is loaded to synthesise them (Studio.load_geometry; grass train "
                                         "geometry --model CKPT trains one for a checkpoint)")
            for a in range(0, len(synth), self.CHUNK):
                chunk = synth[a:a + self.CHUNK]
                hs = [structures[k].hierarchy for k in chunk]
                with self._lock, torch.no_grad():
                    feats = sarf_features(self.model, hs)
                vols.update(zip(chunk, part_volumes(net, None, hs, features=feats)))
        out = []
        for k, s in enumerate(structures):
            if check is not None:
                check()
            out.append(whole_mesh(vols[k] if k in vols else own_volumes(s), res))
        return out

    # --- import ------------------------------------------------------------------------------
    def import_file(self, path: str | Path, progress: Callable[[int, int, str], None] | None = None,
                    check: Callable[[], None] | None = None) -> Structure:
        """A segmented mesh (OBJ / GLB / PLY / STL / OFF) or a JSON box layout → fitted boxes,
        adjacency and symmetry → inferred hierarchy → root code (refined, see
        :meth:`refined_codes`). A layout more than twice as large or small as the model's shapes
        (another unit) is scaled to their size first (``Structure.scale``), and one off their
        centre is centred (see :func:`core.model.infer.model_scale`). Raises
        GrassFormatError for an
        unreadable file, GeometryError / HierarchyError when the parts cannot be structured."""
        from .box import boxes_to_array
        from .model.infer import infer_hierarchy, model_scale, scaled_box
        from .segmented import load_boxes_json, load_parts
        from .structure.analyze import analyze_boxes, analyze_meshes

        path = Path(path)
        say = progress or (lambda *a: None)
        check = check or (lambda: None)  # raises to cancel between stages
        say(0, 4, "reading parts")
        meshes, labels = None, None
        if path.suffix.lower() == ".json":
            boxes = load_boxes_json(path)
            k, c = model_scale(np.concatenate([b.corners() for b in boxes]), self.model.shape_extent)
            if k != 1.0 or np.any(c):
                boxes = [scaled_box(b, k, c) for b in boxes]
            a = analyze_boxes(boxes)
        else:
            meshes, names = load_parts(path)
            if not all(n.startswith("component") for n in names):
                labels = names  # OBJ groups / GLB nodes name the parts
            k, c = model_scale(np.concatenate([np.asarray(m.vertices) for m in meshes]), self.model.shape_extent)
            if k != 1.0 or np.any(c):
                for m in meshes:
                    m.apply_translation(-c)
                    m.apply_scale(k)
            check()
            say(1, 4, f"fitting {len(meshes)} parts")
            a = analyze_meshes(meshes)
        # (another unit, millimetres or inches, is shown, coded and interpolated at the model's
        # size: ``scale`` says by how much it was scaled)
        check()
        say(2, 4, "inferring the hierarchy")
        # the model is locked for one batch of the search at a time (milliseconds), not for the
        # whole search (seconds for many parts), so the GUI thread's live decodes do not wait
        inferred = infer_hierarchy(_StepLocked(self.model, self._lock), a.boxes, a.adjacency, a.symmetries,
                                   check=check)
        check()
        say(3, 4, "fitting the code")
        code = self.refined_codes([inferred.hierarchy], check=check)[0]
        say(4, 4, "done")
        return Structure(path.stem, inferred.hierarchy, "imported", code=code, meshes=meshes,
                         parts=boxes_to_array(a.boxes), labels=labels, code_fitted=True, scale=k)


def own_volumes(s: Structure):
    """The volumes of a structure's own part meshes (:func:`core.partgeom.volume.volumes_of_meshes`),
    each voxelized in its part's box (for :func:`core.partgeom.volume.whole_mesh`). GeometryError
    when it has no meshes, or not one per part box."""
    from .box import boxes_from_array
    from .errors import GeometryError
    from .partgeom.volume import volumes_of_meshes

    if s.meshes is None:
        raise GeometryError(f"{s.name} has no part meshes to make one solid of ({s.note or 'none stored'}); "
                            "synthesise its part geometry first")
    if s.parts is None or len(s.parts) != len(s.meshes):
        raise GeometryError(f"{s.name}: {len(s.meshes)} part meshes but "
                            f"{0 if s.parts is None else len(s.parts)} part boxes; one box per part is needed")
    return volumes_of_meshes(s.meshes, boxes_from_array(s.parts))


def _with_meshes(s: Structure, synth) -> Structure:
    """A copy of ``s`` whose part meshes are the synthesised ones: in part order when its boxes
    stand one to one for its parts, else one part per expanded box (labels carried over where a
    box's part is known)."""
    import dataclasses

    from .box import boxes_to_array

    v = s.view
    bp = v.box_part
    e = len(synth.meshes)
    note = (f"part geometry synthesised (§6); {synth.fallback_count} of {e} parts predicted empty, shown as "
            "their boxes" if synth.fallback_count else "part geometry synthesised (§6)")
    if s.parts is not None and len(s.parts) == e and len(bp) == e and sorted(bp.tolist()) == list(range(e)):
        meshes = [None] * e
        for i, p in enumerate(bp):
            meshes[int(p)] = synth.meshes[i]
        return dataclasses.replace(s, meshes=meshes, note=note, synthesized=True, _view=None)
    labels = None
    if s.labels and len(bp) == e:
        labels = [s.labels[int(p)] if 0 <= p < len(s.labels) else "part" for p in bp]
    out = dataclasses.replace(s, meshes=list(synth.meshes), parts=boxes_to_array(synth.boxes), labels=labels,
                              note=note, synthesized=True, _view=None)
    view = structure_view(out.hierarchy)  # part i is expanded box i (no matching: equal copies could swap)
    view.box_part = np.arange(e, dtype=np.int64)
    out._view = view
    return out

