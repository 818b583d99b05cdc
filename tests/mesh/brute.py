"""Brute-force topology definitions (plain Python dicts and loops), the oracle for
``jaxrtg.mesh.topology`` beside libigl. Written from the definitions, not from the fast code."""

from __future__ import annotations

from collections import defaultdict


def polygons(mesh) -> list[list[int]]:
    return [p.tolist() for p in mesh.polygons()]


def sides(polys):
    """(face, slot, a, b) for every side a -> b with a != b."""
    for f, p in enumerate(polys):
        for i, a in enumerate(p):
            b = p[(i + 1) % len(p)]
            if a != b:
                yield f, i, a, b


def edge_faces(polys) -> dict[tuple[int, int], list[int]]:
    """{(min, max): [face of every side on that edge, in face order]}."""
    out = defaultdict(list)
    for f, _, a, b in sides(polys):
        out[(min(a, b), max(a, b))].append(f)
    return dict(out)


def neighbours(polys) -> dict[int, set[int]]:
    out = defaultdict(set)
    for _, _, a, b in sides(polys):
        out[a].add(b)
        out[b].add(a)
    return dict(out)


def face_components(polys) -> int:
    """Faces connected through shared vertices, by union-find."""
    parent = list(range(len(polys)))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    first_face = {}
    for f, p in enumerate(polys):
        for v in p:
            if v in first_face:
                parent[find(f)] = find(first_face[v])
            else:
                first_face[v] = f
    return len({find(f) for f in range(len(polys))})
