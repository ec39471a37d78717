"""Index plans for batched recursive encoding and decoding.

A :class:`TreePlan` is computed once per hierarchy: its nodes in post-order with types, children,
heights and targets, plus its *decode instances* — one per (start node v, node u in v's
subtree), where v is the root or (for subtree losses) any internal node. :func:`collate` joins
plans into a :class:`Batch` whose encoder levels (all nodes of one height) and decoder levels
(all instances of one relative depth) are index arrays, so that every level of every module is
one matrix product over the whole batch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..hierarchy import Hierarchy, NodeType
from .params import box_to_param, symmetry_to_param

BOX, ADJ, SYM = int(NodeType.BOX), int(NodeType.ADJ), int(NodeType.SYM)


@dataclass
class TreePlan:
    types: np.ndarray  # (T,) int64, post-order
    left: np.ndarray  # (T,) int64, −1 for none; a SYM node's child is its left
    right: np.ndarray  # (T,) int64
    height: np.ndarray  # (T,) int64, leaves 0
    boxes: np.ndarray  # (T, 12) float32, zeros off leaves
    syms: np.ndarray  # (T, 8) float32, zeros off SYM nodes
    inst_node: np.ndarray  # (I,) node of each decode instance
    inst_parent: np.ndarray  # (I,) parent instance, −1 for a start
    inst_slot: np.ndarray  # (I,) 0 = left/only child, 1 = right child
    inst_level: np.ndarray  # (I,) depth below the instance's start
    inst_root: np.ndarray  # (I,) bool, the instance belongs to the decode from the tree's root

    @property
    def n_nodes(self) -> int:
        return len(self.types)


def plan_tree(h: Hierarchy, subtrees: bool = True) -> TreePlan:
    nodes = h.post_order()
    index = {id(n): i for i, n in enumerate(nodes)}
    t = len(nodes)
    types = np.array([int(n.type) for n in nodes], dtype=np.int64)
    left = np.full(t, -1, dtype=np.int64)
    right = np.full(t, -1, dtype=np.int64)
    height = np.zeros(t, dtype=np.int64)
    boxes = np.zeros((t, 12), dtype=np.float32)
    syms = np.zeros((t, 8), dtype=np.float32)
    for i, n in enumerate(nodes):
        ch = n.children
        if n.type is NodeType.BOX:
            boxes[i] = box_to_param(n.box)
        else:
            left[i] = index[id(ch[0])]
            if n.type is NodeType.ADJ:
                right[i] = index[id(ch[1])]
            else:
                syms[i] = symmetry_to_param(n.symmetry)
            height[i] = 1 + max(height[index[id(c)]] for c in ch)
    starts = [t - 1] + ([i for i in range(t - 1) if types[i] != BOX] if subtrees else [])
    inode, iparent, islot, ilevel, iroot = [], [], [], [], []
    for s in starts:
        base = len(inode)
        inode.append(s), iparent.append(-1), islot.append(0), ilevel.append(0), iroot.append(s == t - 1)
        k = base
        while k < len(inode):  # breadth-first over the subtree of s
            u = inode[k]
            for slot, c in enumerate((left[u], right[u])):
                if c >= 0:
                    inode.append(int(c)), iparent.append(k), islot.append(slot)
                    ilevel.append(ilevel[k] + 1), iroot.append(s == t - 1)
            k += 1
    return TreePlan(types, left, right, height, boxes, syms, np.array(inode, np.int64), np.array(iparent, np.int64),
                    np.array(islot, np.int64), np.array(ilevel, np.int64), np.array(iroot, bool))


@dataclass
class Batch:
    n_trees: int
    types: np.ndarray  # (N,)
    boxes: np.ndarray  # (N, 12)
    syms: np.ndarray  # (N, 8)
    roots: np.ndarray  # (B,) node index of each tree's root
    # encoder: per height level h ≥ 1, (adj nodes, their left/right, sym nodes, their child)
    box_nodes: np.ndarray
    enc_levels: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    # decoder
    inst_node: np.ndarray  # (I,)
    inst_tree: np.ndarray  # (I,)
    inst_root: np.ndarray  # (I,) bool
    starts_root: np.ndarray  # instance ids that start a root decode
    starts_sub: np.ndarray  # instance ids that start a subtree decode
    dec_levels: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
    box_inst: np.ndarray  # instances at BOX nodes
    sym_inst_order: np.ndarray  # SYM parent instances in the order their predictions are produced


def collate(plans: list[TreePlan]) -> Batch:
    sizes = np.array([p.n_nodes for p in plans])
    noff = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    isizes = np.array([len(p.inst_node) for p in plans])
    ioff = np.concatenate([[0], np.cumsum(isizes)[:-1]])
    types = np.concatenate([p.types for p in plans])
    left = np.concatenate([np.where(p.left >= 0, p.left + o, -1) for p, o in zip(plans, noff)])
    right = np.concatenate([np.where(p.right >= 0, p.right + o, -1) for p, o in zip(plans, noff)])
    height = np.concatenate([p.height for p in plans])
    boxes = np.concatenate([p.boxes for p in plans])
    syms = np.concatenate([p.syms for p in plans])
    roots = noff + sizes - 1

    enc_levels = []
    for h in range(1, int(height.max()) + 1 if len(height) else 1):
        at = height == h
        adj = np.nonzero(at & (types == ADJ))[0]
        sym = np.nonzero(at & (types == SYM))[0]
        enc_levels.append((adj, left[adj], right[adj], sym, left[sym]))
    box_nodes = np.nonzero(types == BOX)[0]

    inst_node = np.concatenate([p.inst_node + o for p, o in zip(plans, noff)])
    inst_parent = np.concatenate([np.where(p.inst_parent >= 0, p.inst_parent + o, -1) for p, o in zip(plans, ioff)])
    inst_slot = np.concatenate([p.inst_slot for p in plans])
    inst_level = np.concatenate([p.inst_level for p in plans])
    inst_root = np.concatenate([p.inst_root for p in plans])
    inst_tree = np.repeat(np.arange(len(plans)), isizes)
    start = inst_parent < 0
    starts_root = np.nonzero(start & inst_root)[0]
    starts_sub = np.nonzero(start & ~inst_root)[0]
    dec_levels = []
    itypes = types[inst_node]
    for r in range(1, int(inst_level.max()) + 1 if len(inst_level) else 1):
        kids = np.nonzero(inst_level == r)[0]
        par = inst_parent[kids]
        ptype = itypes[par]
        a = ptype == ADJ
        adj_par = np.unique(par[a])
        # children of ADJ parents, aligned with adj_par's order
        pos = np.searchsorted(adj_par, par[a])
        left_kids = np.empty(len(adj_par), np.int64)
        right_kids = np.empty(len(adj_par), np.int64)
        sl = inst_slot[kids[a]]
        left_kids[pos[sl == 0]] = kids[a][sl == 0]
        right_kids[pos[sl == 1]] = kids[a][sl == 1]
        sym_kids = kids[~a]
        dec_levels.append((adj_par, left_kids, right_kids, par[~a], sym_kids))
    box_inst = np.nonzero(itypes == BOX)[0]
    sym_order = np.concatenate([lv[3] for lv in dec_levels]) if dec_levels else np.zeros(0, np.int64)
    return Batch(len(plans), types, boxes, syms, roots, box_nodes, enc_levels, inst_node, inst_tree, inst_root,
                 starts_root, starts_sub, dec_levels, box_inst, sym_order)
