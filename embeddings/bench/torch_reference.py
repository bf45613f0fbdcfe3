#!/usr/bin/env python3
"""PyTorch CPU reference of CAGE's Wide&Deep grasp scorer, for `cage bench train --torch`.

A straightforward PyTorch implementation of the same model as embeddings/src (same features,
sizes, optimiser, batch size and epochs), trained on the examples `cage bench train --dump DIR`
wrote (examples.csv, objects.csv, grasps.csv; train column = the bench's context-aware split):
  wide: sum of one-hot weights (task, class, state, grasp affordance, grasp material, crosses
        task x grasp affordance, state x grasp affordance, task x class, task x state) + bias;
  deep: embeddings of task, state, class, grasp affordance, grasp material; parts encoded by
        relu(Linear([affordance emb; material emb])), mean-pooled with a mask; standardised
        object and grasp descriptors; MLP (relu, dropout) to 3 logits;
  softmax cross-entropy, Adam(lr, betas 0.9/0.999, eps 1e-8), shuffled mini-batches,
  2% of categorical features replaced by the out-of-vocabulary id during training.
Prints `RESULT <name> <value>` lines the bench parses (seconds, MAP).
"""
import argparse
import csv
import math
import random
import time

import torch
import torch.nn as nn


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def floats(text):
    return [float(x) for x in text.split()] if text else []


class Vocab:
    def __init__(self):
        self.index = {}

    def add(self, v):
        if v not in self.index:
            self.index[v] = len(self.index) + 1  # 0 = OOV

    def id(self, v):
        return self.index.get(v, 0)

    def __len__(self):
        return len(self.index) + 1


FIELDS = ["task", "state", "class", "grasp_affordance", "grasp_material"]
CROSSES = [(0, 3), (1, 3), (0, 2), (0, 1)]  # task x gaff, state x gaff, task x class, task x state
WIDE_FIELDS = [0, 2, 1, 3, 4]               # task, class, state, gaff, gmat


class WideDeep(nn.Module):
    def __init__(self, sizes, wide_slots, d, p, dense_g, dense_o, hidden, dropout):
        super().__init__()
        self.wide = nn.Embedding(wide_slots, 3)
        nn.init.zeros_(self.wide.weight)
        self.wide_b = nn.Parameter(torch.zeros(3))
        self.tables = nn.ModuleList([nn.Embedding(sizes[0], d), nn.Embedding(sizes[1], d),
                                     nn.Embedding(sizes[2], d)])
        self.aff = nn.Embedding(sizes[3], d)
        self.mat = nn.Embedding(sizes[4], d)
        for t in list(self.tables) + [self.aff, self.mat]:
            nn.init.normal_(t.weight, 0.0, 0.1)
        self.part = nn.Linear(2 * d, p)
        layers, width = [], 5 * d + p + dense_o + dense_g
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU(), nn.Dropout(dropout)]
            width = h
        layers.append(nn.Linear(width, 3))
        self.mlp = nn.Sequential(*layers)

    def forward(self, cat, wide_ids, part_aff, part_mat, part_mask, obj_dense, grasp_dense):
        wide = self.wide(wide_ids).sum(1) + self.wide_b
        embs = [self.tables[0](cat[:, 0]), self.tables[1](cat[:, 1]), self.tables[2](cat[:, 2]),
                self.aff(cat[:, 3]), self.mat(cat[:, 4])]
        parts = torch.relu(self.part(torch.cat([self.aff(part_aff), self.mat(part_mat)], -1)))
        mask = part_mask.unsqueeze(-1)
        pooled = (parts * mask).sum(1) / mask.sum(1).clamp(min=1.0)
        x = torch.cat(embs + [pooled, obj_dense, grasp_dense], 1)
        return wide + self.mlp(x)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--epochs", type=int, default=150)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--embedding-dim", type=int, default=8)
    ap.add_argument("--part-dim", type=int, default=16)
    ap.add_argument("--hidden", type=int, nargs="*", default=[32, 16])
    ap.add_argument("--dropout", type=float, default=0.1)
    ap.add_argument("--oov-rate", type=float, default=0.02)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    random.seed(a.seed)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s)")

    examples = read_csv(f"{a.data}/examples.csv")
    objects = read_csv(f"{a.data}/objects.csv")
    grasps = read_csv(f"{a.data}/grasps.csv")
    obj_parts = [[tuple(p.split(":")) for p in o["parts"].split("|")] if o["parts"] else [] for o in objects]
    obj_dense = [floats(o["dense"]) for o in objects]
    grasp_dense = [floats(g["dense"]) for g in grasps]
    train = [e for e in examples if e["train"] == "1"]
    test = [e for e in examples if e["train"] == "0"]

    # Vocabulary from the training rows only.
    vocabs = [Vocab() for _ in range(5)]  # task, state, class, affordance, material
    for e in train:
        o = int(e["object"])
        vocabs[0].add(e["task"]); vocabs[1].add(e["state"]); vocabs[2].add(objects[o]["class"])
        vocabs[3].add(e["grasp_affordance"]); vocabs[4].add(e["grasp_material"])
        for aff, mat in obj_parts[o]:
            vocabs[3].add(aff); vocabs[4].add(mat)

    def cat_ids(e):
        o = int(e["object"])
        return [vocabs[0].id(e["task"]), vocabs[1].id(e["state"]), vocabs[2].id(objects[o]["class"]),
                vocabs[3].id(e["grasp_affordance"]), vocabs[4].id(e["grasp_material"])]

    cross_vocab = [dict() for _ in CROSSES]
    for e in train:
        c = cat_ids(e)
        for k, (i, j) in enumerate(CROSSES):
            cross_vocab[k].setdefault((c[i], c[j]), len(cross_vocab[k]) + 1)
    offsets, off = [], 0
    for f in WIDE_FIELDS:
        offsets.append(off); off += len(vocabs[[0, 1, 2, 3, 4][f]])
    for k in range(len(CROSSES)):
        offsets.append(off); off += len(cross_vocab[k]) + 1
    wide_slots = off

    def stats(vectors):
        dim = len(vectors[0]) if vectors and vectors[0] else 0
        t = torch.tensor(vectors, dtype=torch.float64) if dim else torch.zeros(len(vectors), 0, dtype=torch.float64)
        ok = torch.isfinite(t)
        t0 = torch.where(ok, t, torch.zeros_like(t))
        n = ok.sum(0).clamp(min=1)
        mean = t0.sum(0) / n
        var = ((t0 - mean) ** 2 * ok).sum(0) / n
        inv = torch.where(var > 1e-12, 1.0 / var.sqrt(), torch.ones_like(var))
        return mean, inv

    g_mean, g_inv = stats([grasp_dense[int(e["grasp"])] for e in train])
    o_mean, o_inv = stats([obj_dense[int(e["object"])] for e in train])
    max_parts = max(1, max(len(p) for p in obj_parts))

    def tensors(rows):
        cat = torch.tensor([cat_ids(e) for e in rows], dtype=torch.long)
        labels = torch.tensor([int(e["label"]) + 1 for e in rows], dtype=torch.long)
        pa = torch.zeros(len(rows), max_parts, dtype=torch.long)
        pm = torch.zeros(len(rows), max_parts, dtype=torch.long)
        mask = torch.zeros(len(rows), max_parts)
        for i, e in enumerate(rows):
            for j, (aff, mat) in enumerate(obj_parts[int(e["object"])]):
                pa[i, j], pm[i, j], mask[i, j] = vocabs[3].id(aff), vocabs[4].id(mat), 1.0
        def std(vectors, mean, inv):
            t = torch.tensor(vectors, dtype=torch.float64).reshape(len(vectors), -1)
            z = (t - mean) * inv
            return torch.where(torch.isfinite(z), z, torch.zeros_like(z)).float()
        od = std([obj_dense[int(e["object"])] for e in rows], o_mean, o_inv)
        gd = std([grasp_dense[int(e["grasp"])] for e in rows], g_mean, g_inv)
        return cat, labels, pa, pm, mask, od, gd

    # Cross lookup tables (vocabulary id pair -> cross slot; 0 = unseen pair or OOV), vectorised.
    cross_tables = []
    for k, (i, j) in enumerate(CROSSES):
        t = torch.zeros(len(vocabs[i]), len(vocabs[j]), dtype=torch.long)
        for (x, y), slot in cross_vocab[k].items():
            if x and y:
                t[x, y] = slot
        cross_tables.append(t)

    def wide_ids(cat):
        cols = [cat[:, f] + offsets[k] for k, f in enumerate(WIDE_FIELDS)]
        for k, (i, j) in enumerate(CROSSES):
            cols.append(cross_tables[k][cat[:, i], cat[:, j]] + offsets[len(WIDE_FIELDS) + k])
        return torch.stack(cols, 1)

    tr = tensors(train)
    tr_wide = wide_ids(tr[0])
    sizes = [len(v) for v in vocabs]
    model = WideDeep(sizes, wide_slots, a.embedding_dim, a.part_dim, tr[6].shape[1], tr[5].shape[1], a.hidden,
                     a.dropout)
    opt = torch.optim.Adam(model.parameters(), lr=a.lr, betas=(0.9, 0.999), eps=1e-8)
    loss_fn = nn.CrossEntropyLoss()
    n = len(train)
    print(f"train rows {n}, test rows {len(test)}, parameters {sum(p.numel() for p in model.parameters())}")

    start = time.perf_counter()
    cpu_start = time.process_time()
    model.train()
    first = last = None
    for epoch in range(a.epochs):
        perm = torch.randperm(n)
        total = 0.0
        for s in range(0, n, a.batch_size):
            idx = perm[s:s + a.batch_size]
            cat = tr[0][idx].clone()
            wide = tr_wide[idx]
            if a.oov_rate > 0:
                drop = torch.rand(cat.shape) < a.oov_rate
                if drop.any():
                    cat[drop] = 0
                    wide = wide_ids(cat)
            logits = model(cat, wide, tr[2][idx], tr[3][idx], tr[4][idx], tr[5][idx], tr[6][idx])
            loss = loss_fn(logits, tr[1][idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        if first is None:
            first = total / n
        last = total / n
    train_seconds = time.perf_counter() - start
    train_cpu = time.process_time() - cpu_start
    print(f"loss {first:.4f} -> {last:.4f}")
    print(f"RESULT train_seconds {train_seconds:.6f}")
    print(f"RESULT train_cpu_seconds {train_cpu:.6f}")

    # Test MAP(suitable) over contexts with a suitable grasp.
    model.eval()
    te = tensors(test)
    with torch.no_grad():
        p = torch.softmax(model(te[0], wide_ids(te[0]), *te[2:]), 1)[:, 2].tolist()
    by_ctx = {}
    for e, ps in zip(test, p):
        by_ctx.setdefault(e["context"], []).append((ps, int(e["label"])))
    aps = []
    for v in by_ctx.values():
        v.sort(key=lambda x: -x[0])
        hits, ap = 0, 0.0
        for k, (_, lab) in enumerate(v):
            if lab == 1:
                hits += 1
                ap += hits / (k + 1)
        if hits:
            aps.append(ap / hits)
    print(f"RESULT test_map {sum(aps) / max(1, len(aps)):.6f}")

    # Scoring: model forward on n prepared rows (tensors built beforehand: favours torch), and
    # from the walked features (tensors built in the timed loop, like CAGE's Encode + forward).
    for size in (20, 50, 500):
        rows = [test[i % len(test)] for i in range(size)]
        t = tensors(rows)
        w = wide_ids(t[0])
        with torch.no_grad():
            model(t[0], w, *t[2:])
            s0 = time.perf_counter()
            for _ in range(a.repeats):
                torch.softmax(model(t[0], w, *t[2:]), 1)
            secs = (time.perf_counter() - s0) / a.repeats
            # The same, from the walked features (as CAGE's Predict starts): build the tensors
            # (vocabulary ids, parts, standardised descriptors, wide slots), then forward.
            s0 = time.perf_counter()
            for _ in range(a.repeats):
                t = tensors(rows)
                torch.softmax(model(t[0], wide_ids(t[0]), *t[2:]), 1)
            secs_features = (time.perf_counter() - s0) / a.repeats
        print(f"RESULT score_{size}_seconds {secs:.9f}")
        print(f"RESULT score_{size}_from_features_seconds {secs_features:.9f}")


if __name__ == "__main__":
    main()
