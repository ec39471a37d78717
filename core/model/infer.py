"""Hierarchy inference for a flat, unlabelled part layout (§4 "Testing").

Beam search over forests. The search starts from the forest of single parts; a step considers,
for each kept forest, every mergeable subset (adjacent pair or symmetry group, from the structure
analysis; a symmetry may group an assembly whose image is still apart), optionally followed by
every second merge that involves its result (two-step lookahead); all these candidate subtrees
of all kept forests are encoded and decoded (teacher-forced, from their own root codes) in one
batch. A candidate scores by the total
reconstruction error of the forest it leads to — the sum over the forest's trees of their leaf-box
and symmetry errors, boxes compared with the box error the model was trained with
(``GrassAE.score_box_frame``) — so that candidates covering different parts compare on the same parts. The
``beam`` best distinct forests are kept; when they are single trees, the one with the lowest mean
error per leaf is the inferred hierarchy. Candidate plans are composed from their children's plans
rather than re-planned. ``beam=1, lookahead=True, score="subtree"`` is the original greedy search.
With a node prior (:mod:`core.model.prior`), each node a candidate forms also pays for how far its
code lies from the codes of the training shapes' substructures. With ``symmetric``, Wang et al.'s
M1 and M2 decide which merges are open at all (symmetry groups before the assemblies that would
break them), and the scores choose among those.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..box import OrientedBox
from ..errors import HierarchyError
from ..hierarchy import AdjNode, BoxNode, Hierarchy, NodeType, SymNode
from ..structure.symmetry_detect import DetectedSymmetry
from ..structure.synthesis import DisconnectedShapeError, adjacency_sets, components, merge_options
from ..symmetry import Symmetry
from .grassae import DEFAULT_SHAPE_EXTENT, GrassAE
from .params import symmetry_to_param
from .plan import ADJ, BOX, SYM, TreePlan, collate, plan_tree
from .prior import NodePrior


@dataclass
class _Item:
    node: object
    parts: frozenset


def _merge(items, opt, kind):
    if kind == "adj":
        a, b = opt
        return _Item(AdjNode(items[a].node, items[b].node), items[a].parts | items[b].parts), {a, b}
    s, idx, images = opt
    covered = items[idx].parts.union(*[items[o].parts for o in images])
    return _Item(SymNode(items[idx].node, s.symmetry), covered), {idx, *images}


@dataclass
class InferredHierarchy:
    hierarchy: Hierarchy
    node_parts: dict[int, frozenset]  # id(node) → the input parts its subtree covers
    score: float = float("nan")  # the finished tree's score: its summed error (+ its nodes' prior penalties)

    def parts_of(self, node) -> frozenset:
        return self.node_parts[id(node)]


SCORES = ("forest", "subtree")
#: the most touching pairs of parts a layout may have for inference: the search scores every
#: mergeable pair at every step, so its cost grows with parts × pairs (the default set's and the
#: GRASS chairs' shapes have at most 58; the 780 pairs of 40 coincident boxes take about 7 s)
MAX_CONTACTS = 1000
PICKS = ("decode", "recon")


def _leaf_plan(box) -> TreePlan:
    return plan_tree(Hierarchy(BoxNode(box)), subtrees=False)


def _join_plan(kids: list[TreePlan], sym_param=None) -> TreePlan:
    """The root-only plan of ADJ(kids[0], kids[1]) or, with ``sym_param``, SYM(kids[0]), made from
    the children's plans (post-order: the children's nodes, then the new root; one decode instance
    per node, the root's first) without re-planning the subtrees."""
    t = sum(k.n_nodes for k in kids) + 1
    root = t - 1
    types = np.empty(t, np.int64)
    left = np.full(t, -1, np.int64)
    right = np.full(t, -1, np.int64)
    height = np.empty(t, np.int64)
    boxes = np.zeros((t, 12), np.float32)
    syms = np.zeros((t, 8), np.float32)
    inst_node = np.empty(t, np.int64)
    inst_parent = np.empty(t, np.int64)
    inst_slot = np.empty(t, np.int64)
    inst_level = np.empty(t, np.int64)
    inst_node[0], inst_parent[0], inst_slot[0], inst_level[0] = root, -1, 0, 0
    o = 0
    for slot, k in enumerate(kids):
        m = k.n_nodes
        sl = slice(o, o + m)
        types[sl], height[sl], boxes[sl], syms[sl] = k.types, k.height, k.boxes, k.syms
        inner = k.types != BOX
        left[sl][inner] = k.left[inner] + o
        adj = k.types == ADJ
        right[sl][adj] = k.right[adj] + o
        isl = slice(1 + o, 1 + o + m)  # instance ids follow the node offsets (one instance per node)
        inst_node[isl] = k.inst_node + o
        inst_parent[isl] = k.inst_parent + 1 + o
        inst_parent[1 + o] = 0  # the kid's root instance (its first) hangs under the new root
        inst_slot[isl] = k.inst_slot
        inst_slot[1 + o] = slot
        inst_level[isl] = k.inst_level + 1
        o += m
    types[root] = ADJ if sym_param is None else SYM
    left[root] = kids[0].n_nodes - 1
    if sym_param is None:
        right[root] = o - 1
    else:
        syms[root] = sym_param
    height[root] = 1 + max(int(k.height[-1]) for k in kids)
    return TreePlan(types, left, right, height, boxes, syms, inst_node, inst_parent, inst_slot, inst_level,
                    np.ones(t, bool))


class _Orbits:
    """Wang et al.'s precedence of symmetry over assembly (M1, M2) as a constraint on the merges
    of hierarchy inference. Per detected symmetry: part → (orbit id, orbit size), for orbits of
    two or more parts."""

    def __init__(self, symmetries: list[DetectedSymmetry]):
        self.by_sym = {}
        for d in symmetries:
            m = {}
            for o, orbit in enumerate(d.orbits):
                if len(set(orbit)) > 1:
                    for p in orbit:
                        m[p] = (o, len(set(orbit)))
            if m:
                self.by_sym[id(d)] = m

    @staticmethod
    def _status(m: dict, parts) -> str:
        """"moved" (every part in an orbit, one per orbit: the set has a distinct image), "mixed"
        (an orbit held in part by two or more of the parts: a grouping already broke it) or
        "other" (whole orbits, or parts the symmetry leaves alone)."""
        counts: dict[int, int] = {}
        for p in parts:
            if p in m:
                counts[m[p][0]] = counts.get(m[p][0], 0) + 1
        if sum(counts.values()) == len(parts) and all(c == 1 for c in counts.values()):
            return "moved"
        sizes = {m[p][0]: m[p][1] for p in parts if p in m}
        return "mixed" if any(1 < c < sizes[o] for o, c in counts.items()) else "other"

    def breaks(self, a, b) -> bool:
        """Whether assembling parts ``a`` with parts ``b`` breaks a symmetry: one of them has a
        distinct image under it (a group it could form first, M1) and the assembly has none — a
        member assembled with a part the symmetry fixes, or with its own image (which the group
        explains). Two members whose images are apart too (a leg and its foot, M2) keep it."""
        for m in self.by_sym.values():
            sa, sb = self._status(m, a), self._status(m, b)
            if "mixed" not in (sa, sb) and "moved" in (sa, sb) and self._status(m, a | b) != "moved":
                return True
        return False

    def keeps(self, sym: DetectedSymmetry, a, b) -> bool:
        """Whether parts ``a`` and ``b`` are both moved by ``sym`` and stay so together (their
        images apart from them): an assembly that M2 puts before grouping either by ``sym``."""
        m = self.by_sym.get(id(sym))
        return m is not None and self._status(m, a) == "moved" and self._status(m, b) == "moved" \
            and self._status(m, a | b) == "moved"

    def restrict(self, items, adj_opts, sym_opts):
        """The merges M1 and M2 allow (``merge_options``' lists): no assembly that breaks a
        symmetry, and no grouping of an item by a symmetry while it can still be assembled with
        another member of the same symmetry (the leg with its foot before the legs are
        mirrored). If nothing is left, every merge (the symmetries cannot all be kept)."""
        keep = [o for o in adj_opts if not self.breaks(items[o[0]].parts, items[o[1]].parts)]
        if not keep and not sym_opts:
            return adj_opts, sym_opts
        ready = [o for o in sym_opts
                 if not any(o[1] in pair and self.keeps(o[0], items[pair[0]].parts, items[pair[1]].parts)
                            for pair in keep)]
        return keep, ready


def _descriptors(boxes) -> np.ndarray:
    return np.array([np.concatenate([b.center, np.sort(b.lengths)]) for b in boxes]).reshape(-1, 6)


def _set_distance(a: np.ndarray, b: np.ndarray) -> float:
    if not len(a) or not len(b):
        return np.inf
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    return float(d.min(1).mean() + d.min(0).mean())


@dataclass
class _Forest:
    items: list
    maps: list
    score: float  # Σ of the trees' summed reconstruction errors


#: A layout more than RESCALE_RATIO times larger or smaller than the shapes a model was trained
#: on (``GrassAE.shape_extent``; another unit: millimetres, inches), or off their centre by more
#: than OFF_CENTRE of that size, is searched centred and at their size: the model's errors mean
#: nothing at a hundred times its scale. Within those bounds a layout is taken as it is.
RESCALE_RATIO = 2.0
OFF_CENTRE = 0.1


def model_scale(points: np.ndarray, extent: float = DEFAULT_SHAPE_EXTENT) -> tuple[float, np.ndarray]:
    """(k, c): a layout whose boxes' corners (or meshes' vertices) are ``points`` (N, 3), moved
    by −c and scaled by k, is centred and at the size ``extent`` of a model's shapes; (1, 0)
    when it is near enough already (see RESCALE_RATIO)."""
    points = np.asarray(points, float).reshape(-1, 3)
    lo, hi = points.min(0), points.max(0)
    size = float((hi - lo).max())
    if size <= 0:
        return 1.0, np.zeros(3)
    k = 1.0 if 1.0 / RESCALE_RATIO <= size / extent <= RESCALE_RATIO else extent / size
    centre = 0.5 * (lo + hi)
    if k == 1.0 and float(np.abs(centre).max()) <= OFF_CENTRE * extent:
        return 1.0, np.zeros(3)
    return k, centre


def scaled_box(b: OrientedBox, k: float, c: np.ndarray) -> OrientedBox:
    return OrientedBox((b.center - c) * k, b.lengths * k, b.axes)


def scaled_symmetry(s: Symmetry, k: float, c: np.ndarray) -> Symmetry:
    """The group of a layout moved by −c and scaled by k (see :func:`scaled_box`)."""
    return s.mapped(lambda v: v * k, lambda d: d, lambda p: (p - c) * k)


def _rebuilt(inf: "InferredHierarchy", boxes: list[OrientedBox], symmetry_of: dict) -> "InferredHierarchy":
    """The inferred tree with its leaves' boxes and its groups' symmetries replaced (by part, by
    the id of the symmetry searched with): the search's result back in the input's units."""
    parts: dict[int, frozenset] = {}
    made: dict[int, object] = {}
    for n in inf.hierarchy.post_order():  # children before parents, without recursion
        if n.type is NodeType.BOX:
            new = BoxNode(boxes[n.part], part=n.part)
        elif n.type is NodeType.ADJ:
            new = AdjNode(made[id(n.left)], made[id(n.right)])
        else:
            new = SymNode(made[id(n.child)], symmetry_of[id(n.symmetry)])
        made[id(n)] = new
        parts[id(new)] = inf.node_parts[id(n)]
    return InferredHierarchy(Hierarchy(made[id(inf.hierarchy.root)]), parts, inf.score)


def _checked_layout(n: int, adjacency, symmetries) -> tuple[list[tuple[int, int]], list[DetectedSymmetry]]:
    """The adjacency as int pairs and the symmetries, HierarchyError when either names a part
    the layout does not have or an orbit does not fit its group (a reflection pairs two parts; a
    k-fold group's orbit has at most k members, each part once)."""
    try:
        pairs = [(int(a), int(b)) for a, b in adjacency]
    except (TypeError, ValueError, OverflowError):
        raise HierarchyError("adjacency must be pairs of part indices") from None
    bad = [p for p in pairs if not (0 <= p[0] < n and 0 <= p[1] < n)]
    if bad:
        raise HierarchyError(f"adjacency pair {bad[0]} names a part the layout does not have ({n} parts)")
    for s in symmetries:
        k = s.symmetry.fold
        for o in s.orbits:
            if any(not isinstance(x, (int, np.integer)) or not 0 <= int(x) < n for x in o):
                raise HierarchyError(f"a {s.kind} orbit {tuple(o)} names a part the layout does not have ({n} parts)")
            if len(set(o)) != len(o) or len(o) < 2 or len(o) > k or (s.kind == "reflection" and len(o) != 2):
                raise HierarchyError(f"a {s.kind} of order {k} cannot have the orbit {tuple(o)}")
    return pairs, list(symmetries)


def infer_hierarchy(model: GrassAE, boxes: list[OrientedBox], adjacency,
                    symmetries: list[DetectedSymmetry], score: str = "forest", beam: int = 8,
                    lookahead: bool = False, pick: str = "decode", singletons: str = "model",
                    prior: NodePrior | None = None, symmetric: bool = False,
                    check: Callable[[], None] | None = None,
                    progress: Callable[[int, int], None] | None = None) -> InferredHierarchy:
    """The inferred hierarchy (leaves carry their part index) and the parts under each node.

    ``score``: how a candidate merge (with its best two-step continuation) is judged —
    ``"forest"`` (default): the total reconstruction error of the whole forest after the merges
    (Σ over the forest's trees of their summed leaf and symmetry errors), so that candidates that
    cover different parts are compared on the same parts; ``"subtree"``: the mean error per leaf of
    the merged subtree alone (the first implementation). ``beam`` (forest score only): how many
    partial forests are kept at each step (all their candidates still run as one batch); of the
    finished hierarchies the one with the lowest mean error per leaf is returned. ``lookahead``:
    score each first merge by its best second merge (two steps) or by itself alone. ``pick``: how
    the result is chosen among the finished hierarchies — ``"decode"`` (default): encode each to
    its latent mean and free-decode it, as reconstruction does, and keep the one whose decoded
    boxes are nearest the input boxes (symmetric mean nearest-neighbour distance of center and
    sorted lengths, so that lost or extra parts count); ``"recon"``: the lowest teacher-forced
    mean error per leaf. ``singletons`` (forest score): what a part not yet merged adds to its
    forest's error — ``"model"`` (default): the model's reconstruction of the part as a tree of
    its own, which the training losses never ask for, so it is large and grows with the part's
    size and the search tends to merge big parts first (consistently across shapes); ``"zero"``:
    nothing, so that each step takes the merge that reconstructs best (this follows more of the
    grouping rules but gives less consistent hierarchies on the default data set; see the README).
    ``prior`` (:class:`~core.model.prior.NodePrior`): every internal node a candidate forms adds
    the prior's penalty for its code (its negative log density under the internal-node codes of
    the training shapes' hierarchies) to the score, so that near-ties go to substructures the
    training shapes share most often; None (default): reconstruction error alone. ``symmetric``:
    Wang et al.'s rules M1 and M2 as a constraint (:meth:`_Orbits.restrict`): no assembly that
    breaks a detected symmetry (a member of a group assembled with a part the symmetry fixes, or
    with its own image), and no grouping by a symmetry while the member can still be assembled
    with another member of it (a leg with its foot); the scores pick among the merges that
    remain, and every merge is open again when none does. ``check()`` is called before every
    merge step (it may raise to stop: the app's Cancel); ``progress(done, total)`` before every
    one and once at the end (total: the n − 1 merges a binary hierarchy of n parts takes; a
    symmetry merge may take several at once; done never goes back). A layout with more than
    MAX_CONTACTS touching pairs of parts (piles of duplicate or overlapping parts, whose search
    would take minutes) is refused with a HierarchyError."""
    if singletons not in ("model", "zero"):
        raise ValueError(f"singletons must be 'model' or 'zero', got {singletons!r}")
    if score not in SCORES:
        raise ValueError(f"score must be one of {SCORES}, got {score!r}")
    if pick not in PICKS:
        raise ValueError(f"pick must be one of {PICKS}, got {pick!r}")
    forest = score == "forest"
    try:
        beam = max(1, int(beam)) if forest else 1
    except (TypeError, ValueError, OverflowError):
        raise HierarchyError(f"beam must be a whole number ≥ 1, got {beam!r}") from None
    n = len(boxes)
    if n == 0:
        raise HierarchyError("no parts to infer a hierarchy for")
    adjacency, symmetries = _checked_layout(n, adjacency, symmetries)
    k, c = model_scale(np.concatenate([b.corners() for b in boxes]), getattr(model, "shape_extent",
                                                                              DEFAULT_SHAPE_EXTENT))
    if k != 1.0 or np.any(c):  # search centred and at the model's size, answer in the input's units
        scaled = [DetectedSymmetry(scaled_symmetry(d.symmetry, k, c), list(d.orbits)) for d in symmetries]
        back = {id(a.symmetry): d.symmetry for a, d in zip(scaled, symmetries)}
        inf = infer_hierarchy(model, [scaled_box(b, k, c) for b in boxes], adjacency, scaled, score=score, beam=beam,
                              lookahead=lookahead, pick=pick, singletons=singletons, prior=prior,
                              symmetric=symmetric, check=check, progress=progress)
        return _rebuilt(inf, list(boxes), back)
    if len(components(n, adjacency, symmetries)) > 1:
        raise DisconnectedShapeError("parts are not one component under adjacency ∪ symmetry; "
                                     "no hierarchy joins them")
    pairs = len({(min(int(a), int(b)), max(int(a), int(b))) for a, b in adjacency if a != b})
    if pairs > MAX_CONTACTS:
        raise HierarchyError(f"{pairs} pairs of the {n} parts touch (at most {MAX_CONTACTS}): the search over them "
                             "would take minutes. Merge duplicate or overlapping parts first")
    adj = adjacency_sets(n, adjacency)
    # what a forest stranded by its earlier merges may still join: parts in contact, or members
    # of one symmetry orbit (components() above joined the parts by both)
    links = adjacency_sets(n, list(adjacency) + [(o[k], o[k + 1]) for s in symmetries for o in s.orbits
                                                 for k in range(len(o) - 1)])
    orbits = _Orbits(symmetries) if symmetric else None

    def allowed(its, adj_opts, sym_opts, maps):
        if orbits is None or not maps:
            return adj_opts, sym_opts
        return orbits.restrict(its, adj_opts, sym_opts)

    items = [_Item(BoxNode(boxes[i], part=i), frozenset([i])) for i in range(n)]
    plans: dict[int, TreePlan] = {id(it.node): _leaf_plan(boxes[i]) for i, it in enumerate(items)}
    keep: list = []  # keep candidate nodes alive so that id() keys stay unique
    node_parts = {id(it.node): it.parts for it in items}
    sig = {id(it.node): i for i, it in enumerate(items)}  # structural signature, to merge equal forests

    children_of: dict[int, list] = {}
    pen: dict[int, float] = {}

    def merged(its, opt, kind):
        new, drop = _merge(its, opt, kind)
        keep.append(new)
        if kind == "adj":
            a, b = opt
            plans[id(new.node)] = _join_plan([plans[id(its[a].node)], plans[id(its[b].node)]])
            sig[id(new.node)] = ("A", sig[id(its[a].node)], sig[id(its[b].node)])
        else:
            sym, idx, _ = opt
            plans[id(new.node)] = _join_plan([plans[id(its[idx].node)]], symmetry_to_param(sym.symmetry))
            sig[id(new.node)] = ("S", sig[id(its[idx].node)], id(sym))
        node_parts[id(new.node)] = new.parts
        children_of[id(new.node)] = list(new.node.children)  # not a symmetry's images: they leave the tree
        return new, drop

    total: dict[int, float] = {}  # each tree's summed error
    if n > 1:
        if singletons == "zero":
            total = {id(it.node): 0.0 for it in items}
        else:
            e = model.recon_errors(collate([plans[id(it.node)] for it in items]))
            total = {id(it.node): float(v) for it, v in zip(items, e)}
    maps0 = [(s, s.part_maps()) for s in symmetries]
    start = _Forest(items, maps0, sum(total.values()))
    active = [] if n == 1 else [start]  # one part: the leaf is the whole tree
    done: list[_Forest] = [start] if n == 1 else []
    reached = 0
    while active:
        if check is not None:
            check()
        if progress is not None:  # (the most advanced forest of the beam: kept monotone as forests finish)
            reached = max(reached, min(n - 1, n - min(len(st.items) for st in active)))
            progress(reached, n - 1)
        cand_trees, owner, second, minus, firsts_made = [], [], [], [], []
        for st in active:
            adj_opts, sym_opts = merge_options(st.items, adj, st.maps, split_images=True)
            adj_opts, sym_opts = allowed(st.items, adj_opts, sym_opts, st.maps)
            firsts = [("adj", o) for o in adj_opts] + [("sym", o) for o in sym_opts]
            maps = st.maps
            if not firsts:
                maps = []  # a stranded symmetry: finish by adjacency (components() says it is connected)
                adj_opts, _ = merge_options(st.items, adj, maps, split_images=True)
                if not adj_opts:  # a member whose group an earlier merge broke: join it to its images
                    adj_opts, _ = merge_options(st.items, links, maps, split_images=True)
                firsts = [("adj", o) for o in adj_opts]
            for kind, opt in firsts:
                f = len(firsts_made)
                new, drop = merged(st.items, opt, kind)
                rest = [it for k, it in enumerate(st.items) if k not in drop] + [new]
                firsts_made.append((st, new, rest, maps))
                cand_trees.append(new.node)
                owner.append(f)
                second.append(False)
                gone = sum(total[id(st.items[k].node)] for k in drop)
                minus.append(gone)
                if not lookahead:
                    continue
                a2, s2 = merge_options(rest, adj, maps, split_images=True)
                a2, s2 = allowed(rest, a2, s2, maps)
                last = len(rest) - 1
                for kind2, opts in (("adj", [o for o in a2 if last in o]), ("sym", [o for o in s2 if o[1] == last])):
                    for o in opts:
                        nn, drop2 = merged(rest, o, kind2)
                        cand_trees.append(nn.node)
                        owner.append(f)
                        second.append(True)
                        minus.append(gone + sum(total[id(rest[k].node)] for k in drop2 if k != last))
        if not cand_trees:  # (cannot happen for a connected layout; kept from looping or a cryptic error)
            raise HierarchyError("hierarchy inference got stuck: no mergeable parts left")
        batch = collate([plans[id(t)] for t in cand_trees])
        if prior is None:
            errs = model.recon_errors(batch)
        else:
            errs, root_codes = model.recon_errors(batch, with_codes=True)
        leaves = np.array([int((plans[id(t)].types == BOX).sum()) for t in cand_trees])
        sums = errs * leaves
        if prior is not None:
            own = prior.penalty(root_codes)
            for k, t in enumerate(cand_trees):
                pen[id(t)] = float(own[k]) + sum(pen.get(id(c), 0.0) for c in children_of[id(t)])
            extra = np.array([pen[id(t)] for t in cand_trees])
            sums = sums + extra
            errs = errs + extra / np.maximum(leaves, 1)
        for t, v in zip(cand_trees, sums):
            total[id(t)] = float(v)
        owner, second = np.array(owner), np.array(second)
        base = np.array([st.score for st, _, _, _ in firsts_made])
        # the forest's total after the merges, or (subtree score) the merged tree's mean error
        val = base[owner] - np.array(minus) + sums if forest else errs
        # a first merge scores by its best two-step continuation, or by itself if it has none
        sc = np.full(len(firsts_made), np.inf)
        np.minimum.at(sc, owner[second], val[second])
        alone = ~np.isfinite(sc)
        sc[alone] = val[~second][alone]
        nxt, seen = [], set()
        for f in np.argsort(sc, kind="stable"):
            if len(nxt) == beam:
                break
            st, new, rest, maps = firsts_made[f]
            key = frozenset(sig[id(it.node)] for it in rest)
            if key not in seen:
                seen.add(key)
                nxt.append(_Forest(rest, maps, st.score - minus[int(np.nonzero(~second)[0][f])] + total[id(new.node)]))
        done += [st for st in nxt if len(st.items) == 1]
        active = [st for st in nxt if len(st.items) > 1]
    if progress is not None and n > 1:
        progress(n - 1, n - 1)
    # of the finished hierarchies, the lowest mean error per leaf …
    recon = np.array([total.get(id(st.items[0].node), 0.0) / max(int((plans[id(st.items[0].node)].types == BOX).sum()), 1)
                      for st in done])
    order = np.argsort(recon, kind="stable")
    if pick == "decode" and len(done) > 1:  # … or the best free-decoded reconstruction of the input
        mu, _ = model.encode(collate([plans[id(done[i].items[0].node)] for i in order]))
        want = _descriptors(boxes)
        dist = [_set_distance(want, _descriptors(h.expanded_boxes())) for h in model.decode(mu)]
        order = order[np.argsort(dist, kind="stable")]
    best = done[int(order[0])]
    root = best.items[0].node
    in_tree = set()
    stack = [root]
    while stack:
        x = stack.pop()
        in_tree.add(id(x))
        stack.extend(x.children)
    return InferredHierarchy(Hierarchy(root), {k: v for k, v in node_parts.items() if k in in_tree}, float(best.score))


def hierarchy_json(inferred: InferredHierarchy) -> dict:
    """Nested JSON (:func:`core.export.hierarchy_dict`): nodes have ``type`` and ``children``; BOX
    leaves ``part`` and ``box``; SYM nodes ``symmetry`` (kind), ``fold``, ``parameters`` and
    ``members`` (every part the group covers)."""
    from ..export import hierarchy_dict

    return hierarchy_dict(inferred.hierarchy, node_parts=inferred.node_parts)
