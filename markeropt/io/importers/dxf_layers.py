"""Recognise a DXF drawing's layers by name (walls, columns, furniture, …) and choose the layers to read.

By default, when the drawing has layers whose names say "wall" — ``WALLS``, the AIA ``A-WALL…``,
``Wand``/``Wände``, ``Mur``, ``Muro``, ``Pared``, ``Parede``, ``Muur``, ``Ściana``, ``Стена`` … (and
column layers: ``Columns``, ``A-COLS``, ``Stützen`` …) — only those are read; otherwise every layer
except furniture, hatch, dimension, text and title-block layers. The note says which.

Layers whose names say window, door or glass — the AIA ``A-GLAZ…``, ``A-DOOR…``, ``A-WIND…``,
``Window(s)``, ``Door(s)``, ``Glass``, ``Glazing``, ``Fenster``, ``Tür``/``Tuer``/``Türen``, ``Glas`` (a
whole part of the name split at - _ . space, so ``doors_marker`` too) — are *unmountable* by default:
they are read, close rooms and block sight, but take no marker (:func:`unmountable_by_name`).
"""
from __future__ import annotations

import re

__all__ = ["layer_role", "choose_layers", "unmountable_rule", "unmountable_note", "is_door_layer"]

# layer names, matched case-insensitively against the whole name split at - _ . space
_WALL = re.compile(r"(^|[-_ .$|])(a-?wall|walls?|wand|w[aä]nde|waende|mauer\w*|murs?|muros?|pared(es)?|paredes|parede|"
                   r"muur|muren|ściana|sciana|ściany|стена|стены|parete|pareti|wände|s-wall|i-wall)($|[-_ .$|])", re.I)
_COLUMN = re.compile(r"(^|[-_ .$|])(a-?cols?|s-cols?|columns?|colonnes?|columnas?|pilars?|pillars?|st[uü]tzen?|pfeiler|"
                     r"colonne|pilastri)($|[-_ .$|])", re.I)
_IGNORE = re.compile(r"(furn|m[oö]bel|moebel|mobili|mobiliario|meuble|eqpm|equip|hatch|patt|schraff|achurado|hachur|"
                     r"dim|bema[sß]|cota|anno|text|note|titl|title|rahmen|frame|border|defpoints|grid|axis|achse|flor|floor|"
                     r"fliese|tile|pavim|cancel|projection|viewport)", re.I)
_DOOR = r"a-?door|doors?|t[uü]r|tuer|t[uü]ren|tueren"
_OPENING = re.compile(r"(^|[-_ .$|])(" + _DOOR + r"|a-?glaz|a-?wind|windows?|glass|glazing|fenster|glas)($|[-_ .$|])", re.I)
_IS_DOOR = re.compile(r"(^|[-_ .$|])(" + _DOOR + r")($|[-_ .$|])", re.I)
# hatch patterns, dimensions, tags and text of windows and doors (A-GLAZ-PATT, A-DOOR-IDEN) are not openings
_NOT_OPENING = re.compile(r"patt|hatch|schraff|dim|text|anno|iden|note", re.I)


def layer_role(name: str) -> str:
    """``"wall"``, ``"column"``, ``"unmountable"`` (windows, doors, glass), ``"ignore"`` (furniture, hatch,
    dimensions, text, title block, floor pattern) or ``""``."""
    n = str(name)
    if _WALL.search(n) and not re.search(r"patt|hatch|schraff", n, re.I):
        return "wall"
    if _COLUMN.search(n):
        return "column"
    if _OPENING.search(n) and not _NOT_OPENING.search(n):
        return "unmountable"
    if _IGNORE.search(n):
        return "ignore"
    return ""


def choose_layers(pieces, layers, bad_layers, notes):
    """The pieces on the chosen layers (``layers``, or recognised by name), with a note saying which."""
    present = sorted({pc[2] for pc in pieces}, key=str.lower)
    if layers is not None:
        want = {s.lower() for s in layers}
    else:
        walls = [n for n in present if layer_role(n) in ("wall", "column") and n.lower() not in bad_layers]
        if any(layer_role(n) == "wall" for n in walls):
            want = {n.lower() for n in walls}
            rest = [n for n in present if n.lower() not in want and n.lower() not in bad_layers]
            notes.append(f"layers read: {', '.join(walls)} (recognised as walls/columns by name)"
                         + (f"; not read: {', '.join(rest)} (pass --layers to choose)" if rest else ""))
        else:
            ign = [n for n in present if layer_role(n) == "ignore"]
            want = {n.lower() for n in present if n not in ign}
            if ign and not want - bad_layers:
                # names like "4_frame" (timber framing) or "floor" say nothing sure: rather read all than nothing
                want = {n.lower() for n in present}
                notes.append(f"every layer's name suggests furniture, hatch, dimensions, text or a frame ({', '.join(ign)}): "
                             "all read; pass --layers to choose")
            elif ign:
                notes.append(f"layers not read: {', '.join(ign)} (furniture, hatch, dimensions, text or floor pattern by name; "
                             "pass --layers to choose)")
    return [pc for pc in pieces if pc[2].lower() in want or pc[2].lower() in bad_layers]


def is_door_layer(name: str) -> bool:
    """Whether a layer's name says door (``A-DOOR``, ``doors_marker``, ``Tür`` …): its arcs are door swings."""
    return bool(_IS_DOOR.search(str(name))) and not _NOT_OPENING.search(str(name))


def unmountable_rule(layers, unmountable_layers):
    """Which layers are unmountable: a predicate on a layer name and whether it goes by name.

    ``unmountable_layers`` given (even empty): exactly those; else, when ``layers`` is not given, the
    layers whose names say window, door or glass; else none (``layers`` chooses everything read)."""
    if unmountable_layers is not None:
        want = {str(s).lower() for s in unmountable_layers}
        return (lambda n: str(n).lower() in want), False
    if layers is None:
        return (lambda n: layer_role(n) == "unmountable"), True
    return (lambda n: False), False


def unmountable_note(found) -> str:
    """The note naming the layers taken as unmountable by name."""
    return (f"layers taken as unmountable by name (windows, doors, glass: they close rooms and block sight but take "
            f"no marker): {', '.join(sorted(found, key=str.lower))}; pass --unmountable-layers to choose ('' for none)")
