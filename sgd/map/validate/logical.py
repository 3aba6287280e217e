"""ISO 19157 logical consistency: the structure, geometry and topology of the navigation ways."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from sgd.map.validate.base import ValidatorBase, fmt_m, share
from sgd.map.validate.network import FOOT_HIGHWAYS, height_code, parse_int
from sgd.map.validate.report import FigureValue, Severity


def _passes_buildings(tags: dict[str, str]) -> bool:
    """Whether a highway's tags say it is allowed inside or under a building."""
    return (
        tags.get("tunnel", "no") != "no"
        or tags.get("covered", "no") != "no"
        or tags.get("indoor", "no") != "no"
        or tags.get("highway") in ("corridor", "elevator")
        or "level" in tags
    )


class LogicalConsistencyChecks(ValidatorBase):
    """The logical-consistency checks (missing nodes, duplicates, crossings, buildings, ends, components)."""

    # -- logical consistency -------------------------------------------------------------------

    def check_structure(self) -> dict[str, FigureValue]:
        net = self.net
        missing_refs = short = 0
        for k, way in enumerate(net.ways):
            idx = net.way_idx[k]
            absent = way.refs[idx < 0]
            if len(absent):
                missing_refs += len(absent)
                self.error_ways.add(k)
                shown = ", ".join(str(int(r)) for r in absent[:5]) + (" …" if len(absent) > 5 else "")
                self.add(
                    "missing-node",
                    [net.way_ref(k)],
                    net.way_midpoint(k),
                    f"way {way.id} refers to {len(absent)} node(s) not in the data: {shown}",
                )
            if len(set(way.refs.tolist())) < 2:
                short += 1
                self.error_ways.add(k)
                self.add(
                    "short-way",
                    [net.way_ref(k)],
                    net.way_midpoint(k),
                    f"way {way.id} (highway={way.tags.get('highway')}) has {len(set(way.refs.tolist()))} distinct "
                    "node(s); a way needs at least 2",
                )
        for way in self.collected.address_ways:
            absent = way.refs[net.lookup(way.refs) < 0]
            if len(absent):
                missing_refs += len(absent)
                shown = ", ".join(str(int(r)) for r in absent[:5]) + (" …" if len(absent) > 5 else "")
                self.add(
                    "missing-node",
                    [f"way/{way.id}"],
                    (None, None),
                    f"address way {way.id} refers to {len(absent)} node(s) not in the data: {shown}",
                )
        return {"missing_node_refs": missing_refs, "short_ways": short}

    def check_duplicate_nodes(self) -> dict[str, FigureValue]:
        from scipy.sparse import coo_matrix  # lazy: import cost
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        net = self.net
        index = np.array([i for _, i in self._navigation_nodes(point_features=True)], dtype=np.int64)
        groups = 0
        if len(index) > 1:
            tree = cKDTree(np.stack([net.x[index], net.y[index]], axis=1))
            pairs = tree.query_pairs(self.config.duplicate_distance_m, output_type="ndarray")
            if len(pairs):
                m = len(index)
                graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
                _, labels = connected_components(graph, directed=False)
                involved = np.unique(pairs.ravel())
                by_label: dict[int, list[int]] = {}
                for local in involved.tolist():
                    by_label.setdefault(int(labels[local]), []).append(int(index[local]))
                for members in sorted(by_label.values(), key=lambda g: int(net.node_id[g[0]])):
                    groups += 1
                    members.sort(key=lambda i: int(net.node_id[i]))
                    highway_nodes = [i for i in members if net.is_nav[i]]
                    severity: Severity = "error" if len(highway_nodes) >= 2 else "warning"
                    if severity == "error":
                        for i in highway_nodes:
                            self._flag_node_ways(i, error=True)
                    names = ", ".join(str(int(net.node_id[i])) for i in members)
                    self.add(
                        "duplicate-node",
                        [net.node_ref(i) for i in members],
                        self.node_position(members[0]),
                        f"nodes {names} are at the same position"
                        + (" (two of them on highways: the graph is split there)" if severity == "error" else ""),
                        severity=severity,
                    )
        return {"duplicate_node_groups": groups}

    def _flag_node_ways(self, i: int, *, error: bool = False) -> None:
        pairs = self.net.node_way_pairs
        lo, hi = np.searchsorted(pairs[:, 0], [i, i + 1])
        for k in pairs[lo:hi, 1].tolist():
            self.flawed_ways.add(k)
            if error:
                self.error_ways.add(k)

    def check_duplicate_segments(self) -> dict[str, FigureValue]:
        net = self.net
        if not len(net.seg_a):
            return {"duplicate_segments": 0}
        lo = np.minimum(net.seg_a, net.seg_b)
        hi = np.maximum(net.seg_a, net.seg_b)
        keys = lo * max(net.n, 1) + hi
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
        counts = np.diff(np.r_[starts, len(sorted_keys)])
        shared = 0
        groups: dict[tuple[int, ...], list[int]] = {}
        for start, count in zip(starts[counts > 1].tolist(), counts[counts > 1].tolist(), strict=True):
            segs = order[start : start + count]
            way_set = tuple(sorted(set(net.seg_way[segs].tolist())))
            # Adjacent areas (area=yes) share their outline by design.
            if len(way_set) > 1 and all(net.ways[k].tags.get("area") == "yes" for k in way_set):
                continue
            shared += 1
            groups.setdefault(way_set, []).append(int(segs[0]))
        for way_set, firsts in sorted(groups.items(), key=lambda item: [net.ways[k].id for k in item[0]]):
            s = firsts[0]
            mid = net.latlon(
                float((net.x[net.seg_a[s]] + net.x[net.seg_b[s]]) / 2),
                float((net.y[net.seg_a[s]] + net.y[net.seg_b[s]]) / 2),
            )
            self.flawed_ways.update(way_set)
            if len(way_set) == 1:
                text = f"way {net.ways[way_set[0]].id} runs {len(firsts)} segment(s) twice"
            else:
                text = "ways " + ", ".join(str(net.ways[k].id) for k in way_set) + f" share {len(firsts)} segment(s)"
            first = (int(net.node_id[net.seg_a[s]]), int(net.node_id[net.seg_b[s]]))
            self.add(
                "duplicate-segment", [net.way_ref(k) for k in way_set], mid, f"{text} (first: {first[0]}–{first[1]})"
            )
        return {"duplicate_segments": shared}

    def check_crossings(self) -> dict[str, FigureValue]:
        """Crossing ways and self-intersections from one STRtree self-query of all segments."""
        import shapely  # lazy: import cost

        net = self.net
        crossings = self_hits = 0
        if len(net.seg_a) > 1:
            hits = self.tree.query(self.segments, predicate="intersects")
            i, j = hits[0], hits[1]
            keep = i < j
            i, j = i[keep], j[keep]
            a1, b1, a2, b2 = net.seg_a[i], net.seg_b[i], net.seg_a[j], net.seg_b[j]
            share = (a1 == a2) | (a1 == b2) | (b1 == a2) | (b1 == b2)
            i, j = i[~share], j[~share]
            # Segments of one way are at one height; other pairs meet only at the same height.
            keep = net.height_code[net.seg_way[i]] == net.height_code[net.seg_way[j]]
            i, j = i[keep], j[keep]
            same_way = net.seg_way[i] == net.seg_way[j]
            if len(i):
                points = shapely.centroid(shapely.intersection(self.segments[i], self.segments[j]))
                px, py = shapely.get_x(points), shapely.get_y(points)
                tol = self.config.duplicate_distance_m
                is_end = self._end_mask()

                def near(end: NDArray[np.int64]) -> NDArray[np.bool_]:
                    return np.asarray(np.hypot(net.x[end] - px, net.y[end] - py) <= tol)

                at_1 = [near(net.seg_a[i]), near(net.seg_b[i])]
                at_2 = [near(net.seg_a[j]), near(net.seg_b[j])]
                ends = (
                    (at_1[0] & is_end[net.seg_a[i]])
                    | (at_1[1] & is_end[net.seg_b[i]])
                    | (at_2[0] & is_end[net.seg_a[j]])
                    | (at_2[1] & is_end[net.seg_b[j]])
                )
                # Endpoint on endpoint is a duplicate node; a way's end on a way is an unconnected end.
                dup = (at_1[0] | at_1[1]) & (at_2[0] | at_2[1])
                report = ~(ends | dup) | same_way
                seen: set[tuple[int, int, float, float]] = set()
                for n in np.flatnonzero(report).tolist():
                    k1, k2 = int(net.seg_way[i[n]]), int(net.seg_way[j[n]])
                    key = (min(k1, k2), max(k1, k2), round(float(px[n]), 1), round(float(py[n]), 1))
                    if key in seen:
                        continue
                    seen.add(key)
                    position = net.latlon(float(px[n]), float(py[n]))
                    if k1 == k2:
                        self_hits += 1
                        self.flawed_ways.add(k1)
                        self.add(
                            "self-intersection",
                            [net.way_ref(k1)],
                            position,
                            f"way {net.ways[k1].id} crosses itself",
                        )
                    else:
                        crossings += 1
                        self.flawed_ways.update((k1, k2))
                        w1, w2 = sorted((net.ways[k1], net.ways[k2]), key=lambda w: w.id)
                        self.add(
                            "crossing-ways",
                            [f"way/{w1.id}", f"way/{w2.id}"],
                            position,
                            f"way {w1.id} (highway={w1.tags.get('highway')}) and way {w2.id} "
                            f"(highway={w2.tags.get('highway')}) cross at the same height without a shared node",
                        )
        # A way passing one of its nodes twice (other than closing a ring) also crosses itself.
        for k, idx in enumerate(net.way_idx):
            idx = idx[idx >= 0]
            if len(idx) > 2 and idx[0] == idx[-1]:
                idx = idx[:-1]
            if len(idx) < 2:
                continue
            values, counts = np.unique(idx, return_counts=True)
            for node in values[counts > 1].tolist():
                self_hits += 1
                self.flawed_ways.add(k)
                self.add(
                    "self-intersection",
                    [net.way_ref(k), net.node_ref(node)],
                    self.node_position(node),
                    f"way {net.ways[k].id} passes node {int(net.node_id[node])} {int(counts[values == node][0])} times",
                )
        return {"crossings": crossings, "self_intersections": self_hits}

    def check_buildings(self) -> dict[str, FigureValue]:
        """Highways through buildings and highways drawn on their walls."""
        return {**self._check_through_buildings(), **self._check_building_walls()}

    def _check_through_buildings(self) -> dict[str, FigureValue]:
        """Highways running through buildings (JOSM's "Crossing building/highway").

        A segment counts with its length inside the building's outline shrunk by
        ``building_tolerance_m``; a way with at least ``building_overlap_m`` inside one
        building, at the building's height (layer) and without passage tags, is a finding.
        Routes on such a way lead into a wall.
        """
        import shapely  # lazy: import cost

        net, config = self.net, self.config
        outlines: list[Any] = []
        owners: list[tuple[int, dict[str, str]]] = []
        for way_id, refs, tags in self.collected.buildings:
            idx = net.lookup(np.frombuffer(refs, dtype=np.int64))
            if (idx < 0).any():
                continue
            outlines.append(np.column_stack([net.x[idx], net.y[idx]]))
            owners.append((way_id, tags))
        if not outlines or not len(net.seg_a):
            return {"highways_in_buildings": 0}
        polygons = shapely.make_valid(shapely.polygons([shapely.linearrings(o) for o in outlines]))
        cores = shapely.buffer(polygons, -config.building_tolerance_m)
        seg_i, poly_j = shapely.STRtree(cores).query(self.segments, predicate="intersects")
        exempt = np.array([_passes_buildings(w.tags) for w in net.ways], dtype=bool)
        keep = ~exempt[net.seg_way[seg_i]]
        seg_i, poly_j = seg_i[keep], poly_j[keep]
        if not len(seg_i):
            return {"highways_in_buildings": 0}
        pieces = shapely.intersection(self.segments[seg_i], cores[poly_j])
        inside = shapely.length(pieces)
        totals: dict[tuple[int, int], float] = {}
        where: dict[tuple[int, int], Any] = {}
        for n in np.flatnonzero(inside > 0).tolist():
            k, j = int(net.seg_way[seg_i[n]]), int(poly_j[n])
            building_layer = parse_int(owners[j][1].get("layer")) or 0
            if height_code(net.ways[k].tags)[0] != building_layer:
                continue  # a bridge over it, a tunnel under it
            totals[(k, j)] = totals.get((k, j), 0.0) + float(inside[n])
            if (k, j) not in where or inside[n] > shapely.length(where[(k, j)]):
                where[(k, j)] = pieces[n]
        found = 0
        for (k, j), metres in sorted(totals.items(), key=lambda item: (net.ways[item[0][0]].id, owners[item[0][1]][0])):
            if metres < config.building_overlap_m:
                continue
            found += 1
            self.flawed_ways.add(k)
            way, (building_id, building_tags) = net.ways[k], owners[j]
            point = shapely.centroid(where[(k, j)])
            name = f" ({building_tags['name']!r})" if "name" in building_tags else ""
            self.add(
                "highway-in-building",
                [f"way/{way.id}", f"way/{building_id}"],
                net.latlon(float(shapely.get_x(point)), float(shapely.get_y(point))),
                f"way {way.id} (highway={way.tags.get('highway')}) runs {metres:.1f} m inside building "
                f"{building_id}{name} (building={building_tags.get('building')}) at its height, without "
                "tunnel=building_passage, covered=* or indoor=*",
            )
        return {"highways_in_buildings": found}

    def _check_building_walls(self) -> dict[str, FigureValue]:
        """Highways drawn on a building's wall: segments that are edges of its outline.

        A pedestrian area glued to the houses around it shares their outlines; a route along
        such an edge runs on the wall, and of the two lanes beside it one lies inside the
        building. ``building_overlap_m`` of shared edge make a finding (per way and building).
        """
        net = self.net
        edges: dict[tuple[int, int], int] = {}
        for k, (_way_id, refs, _tags) in enumerate(self.collected.buildings):
            ids = np.frombuffer(refs, dtype=np.int64)
            for a, b in zip(ids[:-1].tolist(), ids[1:].tolist(), strict=True):
                edges[(min(a, b), max(a, b))] = k
        if not edges or not len(net.seg_a):
            return {"highways_on_walls": 0}
        ida, idb = net.node_id[net.seg_a], net.node_id[net.seg_b]
        shared: dict[tuple[int, int], float] = {}
        where: dict[tuple[int, int], int] = {}
        for n, (a, b) in enumerate(zip(ida.tolist(), idb.tolist(), strict=True)):
            owner = edges.get((min(a, b), max(a, b)))
            if owner is None:
                continue
            key = (int(net.seg_way[n]), owner)
            shared[key] = shared.get(key, 0.0) + float(net.seg_len[n])
            if key not in where or net.seg_len[n] > net.seg_len[where[key]]:
                where[key] = n
        found = 0
        for (w, k), metres in sorted(shared.items(), key=lambda item: (net.ways[item[0][0]].id, item[0][1])):
            if metres < self.config.building_overlap_m or _passes_buildings(net.ways[w].tags):
                continue
            found += 1
            self.flawed_ways.add(w)
            way = net.ways[w]
            building_id, _refs, building_tags = self.collected.buildings[k]
            n = where[(w, k)]
            mx = 0.5 * (net.x[net.seg_a[n]] + net.x[net.seg_b[n]])
            my = 0.5 * (net.y[net.seg_a[n]] + net.y[net.seg_b[n]])
            name = f" ({building_tags['name']!r})" if "name" in building_tags else ""
            self.add(
                "highway-on-wall",
                [f"way/{way.id}", f"way/{building_id}"],
                net.latlon(float(mx), float(my)),
                f"way {way.id} (highway={way.tags.get('highway')}) runs {metres:.1f} m on the wall of building "
                f"{building_id}{name}: it shares the building's outline, so a route along it runs on the wall",
            )
        return {"highways_on_walls": found}

    def _end_mask(self) -> NDArray[np.bool_]:
        """Nodes that end a navigation way and occur nowhere else in the network."""
        if self._ends is not None:
            return self._ends
        net = self.net
        mask = np.zeros(net.n, dtype=bool)
        for idx in net.way_idx:
            if len(idx) >= 2 and idx[0] != idx[-1]:
                for end in (idx[0], idx[-1]):
                    if end >= 0 and net.occurrence[end] == 1:
                        mask[end] = True
        self._ends = mask
        return mask

    def check_unconnected_ends(self) -> dict[str, FigureValue]:
        import shapely  # lazy: import cost

        net = self.net
        ends_mask = self._end_mask()
        ends = np.flatnonzero(ends_mask)
        # noexit=yes says the end is real; an entrance is where a footway is meant to end.
        ends = np.array(
            [
                e
                for e in ends.tolist()
                if not (
                    net.node_tags.get(int(net.node_id[e]), {}).get("noexit") == "yes"
                    or "entrance" in net.node_tags.get(int(net.node_id[e]), {})
                )
            ],
            dtype=np.int64,
        )
        # JOSM #19568: an end on a walkable area (a pedestrian area, a square, a platform) is connected
        ends = ends[~self._on_walk_area(ends)] if len(ends) else ends
        found = 0
        if len(ends) and len(net.seg_a):
            pairs = net.node_way_pairs
            owner = pairs[np.searchsorted(pairs[:, 0], ends), 1]  # an end is on exactly one way
            points = shapely.points(net.x[ends], net.y[ends])
            hits = self.tree.query(points, predicate="dwithin", distance=self.config.end_distance_m)
            p, s = hits[0], hits[1]
            other = net.seg_way[s]
            keep = (other != owner[p]) & (net.height_code[other] == net.height_code[owner[p]])
            p, s, other = p[keep], s[keep], other[keep]
            connected = self._connected_way_pairs()
            if len(p) and connected:
                w = len(net.ways)
                keys = np.minimum(owner[p], other) * w + np.maximum(owner[p], other)
                keep = ~np.isin(keys, np.fromiter(connected, dtype=np.int64, count=len(connected)))
                p, s, other = p[keep], s[keep], other[keep]
            if len(p):
                distance = shapely.distance(points[p], self.segments[s])
                # Nearest way first; equally near ways (to the millimetre) by id, so the report is stable.
                other_ids = np.array([net.ways[k].id for k in other.tolist()], dtype=np.int64)
                order = np.lexsort((other_ids, np.round(distance, 3), p))
                first = order[np.r_[True, p[order][1:] != p[order][:-1]]]
                joined = self._joined_nearby([(int(ends[p[n]]), int(other[n])) for n in first.tolist()])
                for n, near in zip(first.tolist(), joined, strict=True):
                    if near:
                        continue  # JOSM #18106: already joined to that way through a short path
                    e = int(ends[p[n]])
                    k, m = int(owner[p[n]]), int(other[n])
                    found += 1
                    self.flawed_ways.add(k)
                    self.add(
                        "unconnected-end",
                        [net.node_ref(e), net.way_ref(k), net.way_ref(m)],
                        self.node_position(e),
                        f"way {net.ways[k].id} ends at node {int(net.node_id[e])}, {fmt_m(float(distance[n]))} "
                        f"from way {net.ways[m].id} (highway={net.ways[m].tags.get('highway')}), not connected "
                        f"(snap distance {self.config.end_distance_m:g} m)",
                    )
        return {"unconnected_ends": found}

    def _on_walk_area(self, ends: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Which ends lie on (inside or on the outline of) a walkable area."""
        import shapely  # lazy: import cost

        net = self.net
        polygons = []
        for _way_id, refs in self.collected.walk_areas:
            idx = net.lookup(np.frombuffer(refs, dtype=np.int64))
            idx = idx[idx >= 0]
            if len(idx) >= 4:
                polygon = shapely.Polygon(np.stack([net.x[idx], net.y[idx]], axis=1))
                polygons.append(polygon if polygon.is_valid else shapely.make_valid(polygon))
        if not polygons or not len(ends):
            return np.zeros(len(ends), dtype=bool)
        areas = shapely.STRtree(polygons)
        hits = areas.query(shapely.points(net.x[ends], net.y[ends]), predicate="dwithin", distance=0.05)
        on = np.zeros(len(ends), dtype=bool)
        on[hits[0]] = True
        return on

    def _joined_nearby(self, candidates: list[tuple[int, int]]) -> list[bool]:
        """For (end node, way): whether the network already joins them by a path of at most three
        times the snap distance (JOSM #18106: the end is connected, only not directly)."""
        if not candidates:
            return []
        from scipy.sparse import coo_matrix  # lazy: import cost
        from scipy.sparse.csgraph import dijkstra

        net = self.net
        n = net.n
        graph = coo_matrix(
            (np.r_[net.seg_len, net.seg_len], (np.r_[net.seg_a, net.seg_b], np.r_[net.seg_b, net.seg_a])), shape=(n, n)
        ).tocsr()
        sources = sorted({e for e, _ in candidates})
        row = {e: i for i, e in enumerate(sources)}
        limit = 3.0 * self.config.end_distance_m
        reached = dijkstra(graph, indices=sources, limit=limit)
        out = []
        for e, m in candidates:
            idx = net.way_idx[m]
            idx = idx[idx >= 0]
            out.append(bool(len(idx)) and bool(np.isfinite(reached[row[e], idx]).any()))
        return out

    def check_sidewalks_and_crossings(self) -> dict[str, FigureValue]:
        """Issue 18: a road whose sidewalks are mapped separately has a footway beside it; a
        crossing node is on a road and on a way on foot (or on a road whose sidewalks are tagged on it)."""
        import shapely  # lazy: import cost

        net = self.net
        collected = self.collected
        missing = 0
        foot_way = np.array(
            [w.tags.get("highway") in FOOT_HIGHWAYS or w.tags.get("footway") == "sidewalk" for w in net.ways],
            dtype=bool,
        )
        reach = self.config.sidewalk_distance_m
        for road in collected.separate_roads:
            idx = net.lookup(road.refs)
            idx = idx[idx >= 0]
            if len(idx) < 2:
                continue
            line = shapely.LineString(np.stack([net.x[idx], net.y[idx]], axis=1))
            hits = self.tree.query(line, predicate="dwithin", distance=reach) if len(net.seg_a) else np.empty(0, int)
            if len(hits) and foot_way[net.seg_way[hits]].any():
                continue
            missing += 1
            mid = idx[len(idx) // 2]
            self.add(
                "sidewalk-separate-missing",
                [f"way/{road.id}"],
                self.node_position(int(mid)),
                f"way {road.id} (highway={road.tags.get('highway')}) says its sidewalks are mapped separately "
                f"(sidewalk=separate) but no footway lies within {reach:g} m of it",
            )
        unjoined = 0
        for node_id, tags in sorted(net.node_tags.items()):
            if tags.get("highway") != "crossing":
                continue
            on_road = node_id in collected.road_nodes
            on_foot = node_id in collected.foot_nodes or node_id in collected.sidewalk_roads
            if on_road and on_foot:
                continue
            i = int(net.lookup([node_id])[0])
            if i < 0:
                continue
            unjoined += 1
            if on_road:
                # the mapping is incomplete either way; sgd's mesh still crosses there when it assumes
                # the road's sidewalks (augment's roads.untagged_sidewalks: secondary, tertiary)
                what = (
                    "on a road but on no footway (and the road tags no sidewalk): a walker can use it only "
                    "from sidewalks sgd assumes (roads.untagged_sidewalks)"
                )
            else:
                what = "not on any road: a walker cannot use it to cross"
            self.add(
                "crossing-unjoined", [f"node/{node_id}"], self.node_position(i), f"crossing node {node_id} is {what}"
            )
        return {"separate_sidewalks_missing": missing, "crossings_unjoined": unjoined}

    def _connected_way_pairs(self) -> set[int]:
        """Keys min·W+max of navigation way pairs that share a node."""
        net = self.net
        pairs = net.node_way_pairs
        w = len(net.ways)
        keys: set[int] = set()
        if not len(pairs):
            return keys
        multi = net.degree[pairs[:, 0]] > 1
        shared = pairs[multi]
        starts = np.flatnonzero(np.r_[True, shared[1:, 0] != shared[:-1, 0]]) if len(shared) else np.empty(0, int)
        bounds = np.r_[starts, len(shared)]
        for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
            ways = shared[lo:hi, 1].tolist()
            for x in range(len(ways)):
                for y in range(x + 1, len(ways)):
                    a, b = ways[x], ways[y]
                    keys.add(min(a, b) * w + max(a, b))
        return keys

    def check_components(self) -> dict[str, FigureValue]:
        from scipy.sparse import coo_matrix  # lazy: import cost
        from scipy.sparse.csgraph import connected_components

        net = self.net
        nav = np.flatnonzero(net.is_nav)
        if not len(nav):
            return {"components": 0, "largest_component_ways": 0, "largest_component_share": None}
        graph = coo_matrix((np.ones(len(net.seg_a)), (net.seg_a, net.seg_b)), shape=(net.n, net.n))
        _, labels = connected_components(graph, directed=False)
        nav_labels = labels[nav]
        unique, node_counts = np.unique(nav_labels, return_counts=True)
        slot = {int(label): n for n, label in enumerate(unique.tolist())}
        length = np.zeros(len(unique))
        if len(net.seg_a):
            np.add.at(length, np.searchsorted(unique, labels[net.seg_a]), net.seg_len)
        way_lists: list[list[int]] = [[] for _ in unique]
        for k, idx in enumerate(net.way_idx):
            present = idx[idx >= 0]
            if len(present):
                way_lists[slot[int(labels[present[0]])]].append(k)
        largest = int(np.lexsort((-node_counts, -length))[0])
        total = float(length.sum())
        for c in sorted(
            range(len(unique)), key=lambda c: (-length[c], -node_counts[c], [net.ways[k].id for k in way_lists[c]])
        ):
            if c == largest:
                continue
            ways = sorted(way_lists[c], key=lambda k: net.ways[k].id)
            self.flawed_ways.update(ways)
            self.add(
                "disconnected-component",
                [net.way_ref(k) for k in ways],
                net.way_midpoint(ways[0]) if ways else (None, None),
                f"{len(ways)} way(s), {int(node_counts[c])} node(s), {fmt_m(float(length[c]))} of walkable network "
                f"not connected to the largest part ({len(way_lists[largest])} ways, {fmt_m(float(length[largest]))})",
            )
        self.component_share = share(float(length[largest]), total) if total else 1.0
        return {
            "components": len(unique),
            "largest_component_ways": len(way_lists[largest]),
            "largest_component_share": self.component_share,
        }
