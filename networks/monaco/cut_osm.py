"""Cut an OpenStreetMap XML file to a lon/lat box (how networks/monaco/monaco.osm was made).

    python networks/monaco/cut_osm.py SOURCE.osm networks/monaco/monaco.osm \
        --box 7.4205,43.7355,7.4285,43.7415

Keeps the nodes inside the box and every way clipped to them (a way that leaves the box and comes
back is split into one way per inside run; extra pieces get new negative ids); ways with fewer than
two inside nodes and all relations are dropped (their members would dangle). Tags are kept as they
are. Run once by hand; nothing in sncosim reads the source file.
"""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET


def cut(source: str, dest: str, box: tuple[float, float, float, float]) -> tuple[int, int]:
    """Write the cut of ``source`` to ``dest``; returns (nodes, ways) kept."""
    west, south, east, north = box
    root = ET.parse(source).getroot()
    inside = {n.get("id") for n in root.iter("node")
              if west <= float(n.get("lon")) <= east and south <= float(n.get("lat")) <= north}
    out = ET.Element("osm", {"version": "0.6", "generator": "sncosim networks/monaco/cut_osm.py"})
    ET.SubElement(out, "bounds", {"minlat": f"{south}", "minlon": f"{west}", "maxlat": f"{north}",
                                  "maxlon": f"{east}"})
    used: set[str] = set()
    ways = []
    next_id = -10_000_000
    for way in root.iter("way"):
        refs = [nd.get("ref") for nd in way.iter("nd")]
        runs, run = [], []
        for r in refs:
            if r in inside:
                run.append(r)
            elif run:
                runs.append(run)
                run = []
        if run:
            runs.append(run)
        tags = [t for t in way.iter("tag")]
        for k, run in enumerate(r for r in runs if len(r) >= 2):
            wid = way.get("id")
            if k:
                wid, next_id = str(next_id), next_id - 1
            ways.append((wid, run, tags))
            used.update(run)
    nodes = 0
    for n in root.iter("node"):
        if n.get("id") in used:
            out.append(n)
            nodes += 1
    for wid, run, tags in ways:
        w = ET.SubElement(out, "way", {"id": wid, "version": "1"})
        for r in run:
            ET.SubElement(w, "nd", {"ref": r})
        for t in tags:
            w.append(t)
    ET.indent(out, space=" ")
    ET.ElementTree(out).write(dest, encoding="utf-8", xml_declaration=True)
    return nodes, len(ways)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("source")
    p.add_argument("dest")
    p.add_argument("--box", required=True, help="west,south,east,north in degrees")
    a = p.parse_args()
    box = tuple(float(v) for v in a.box.split(","))
    if len(box) != 4:
        p.error("--box takes 4 numbers")
    print("kept %d nodes, %d ways" % cut(a.source, a.dest, box))


if __name__ == "__main__":
    main()
