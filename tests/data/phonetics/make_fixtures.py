#!/usr/bin/env python3
"""Writes the phoneme-script fixtures of tests/phonetics.rs in the exact layouts the tools
produce: Praat's long and short TextGrid text forms (UTF-8, and UTF-16LE with a BOM as Praat
writes non-ASCII text), MBROLA .pho, HTK and HTS .lab (100 ns units) and the native RON.
Run from this directory: python3 make_fixtures.py"""
import random

random.seed(4)
VOWELS = set("i e E a A O o u y 2 9 @ e~ a~ o~ 9~ I i: { A: Q V U u: O: 3:".split())

def dur(p):
    if p == "_":
        return 0.15
    if p in VOWELS:
        return round(random.uniform(0.08, 0.15), 3)
    return round(random.uniform(0.05, 0.10), 3)

def timed(phones, durs=None):
    t, out = 0.0, []
    for k, p in enumerate(phones):
        d = durs[k] if durs else dur(p)
        out.append((p, round(t, 6), round(t + d, 6)))
        t += d
    return out

def num(x):
    return ("%.6f" % x).rstrip("0").rstrip(".") if x != int(x) else str(int(x))

def textgrid_long(tiers, xmax):
    s = ['File type = "ooTextFile"', 'Object class = "TextGrid"', '', 'xmin = 0 ', f'xmax = {num(xmax)} ',
         'tiers? <exists> ', f'size = {len(tiers)} ', 'item []: ']
    for i, (name, items) in enumerate(tiers, 1):
        s += [f'    item [{i}]:', '        class = "IntervalTier" ', f'        name = "{name}" ',
              '        xmin = 0 ', f'        xmax = {num(xmax)} ', f'        intervals: size = {len(items)} ']
        for j, (lab, a, b) in enumerate(items, 1):
            lab = "" if lab == "_" else lab
            s += [f'        intervals [{j}]:', f'            xmin = {num(a)} ', f'            xmax = {num(b)} ',
                  f'            text = "{lab}" ']
    return "\n".join(s) + "\n"

def textgrid_short(tiers, xmax):
    s = ['File type = "ooTextFile"', 'Object class = "TextGrid"', '', '0', num(xmax), '<exists>', str(len(tiers))]
    for name, items in tiers:
        s += ['"IntervalTier"', f'"{name}"', '0', num(xmax), str(len(items))]
        for lab, a, b in items:
            lab = "" if lab == "_" else lab
            s += [num(a), num(b), f'"{lab}"']
    return "\n".join(s) + "\n"

def words(items, spans):
    out = []
    for w, i, j in spans:
        out.append((w, items[i][1], items[j][2]))
    return out

IPA = {"S": "ʃ", "Z": "ʒ", "R": "ʁ", "o~": "ɔ̃", "a~": "ɑ̃", "e~": "ɛ̃", "E": "ɛ", "O": "ɔ", "2": "ø", "9": "œ",
       "@": "ə", "H": "ɥ", "J": "ɲ", "g": "ɡ"}

def ipa(p):
    return IPA.get(p, p)

# A: French sentence, long TextGrid, SAMPA, two tiers.
a = "_ b o~ Z u R _ m a m i _ v u f i n i _ p y b o _".split()
A = timed(a)
spans = [("", 0, 0), ("bonjour", 1, 5), ("", 6, 6), ("mamie", 7, 10), ("", 11, 11), ("vous", 12, 13),
         ("finit", 14, 17), ("", 18, 18), ("pubot", 19, 22), ("", 23, 23)]
open("bonjour_long.TextGrid", "w").write(textgrid_long([("words", words(A, spans)), ("phones", A)], A[-1][2]))
# The same in IPA, UTF-16LE with BOM, Praat's long form.
Ai = [(ipa(p), s, e) for p, s, e in A]
open("bonjour_utf16.TextGrid", "wb").write(b"\xff\xfe" + textgrid_long([("words", words(Ai, spans)), ("phones", Ai)], A[-1][2]).encode("utf-16-le"))
# istry / istri, short form, IPA, tier named "segments".
for name, last in (("istry", "y"), ("istri", "i")):
    ph = ["_", "i", "s", "t", "R", last, "_"]
    T = timed(ph, [0.15, 0.12, 0.09, 0.06, 0.06, 0.14, 0.15])
    open(f"{name}.TextGrid", "w").write(textgrid_short([("segments", [(ipa(p), s, e) for p, s, e in T])], T[-1][2]))
# MBROLA .pho, French, with pitch pairs and comments.
pho = "_ p a p a _ b i b u _ m o m i _ f a v u _ o p u _ i v i _".split()
P = timed(pho)
lines = ["; fixture: bilabials and labiodentals between vowels", "; phoneme duration(ms) [position% pitch(Hz)]..."]
for p, s, e in P:
    ms = round((e - s) * 1000)
    pitch = f" 0 {random.randint(100, 130)} 50 {random.randint(110, 140)}" if p != "_" else ""
    lines.append(f"{p} {ms}{pitch}")
lines.insert(8, "#")
open("papa.pho", "w").write("\n".join(lines) + "\n")
# HTK .lab, English, SAMPA, with score and word columns.
en = "sil h @ l @U w 3: l d sp b i: f v { t sp p u: m i: sil".split()
E = timed(en)
with open("hello.lab", "w") as f:
    for p, s, e in E:
        f.write(f"{round(s * 1e7)} {round(e * 1e7)} {p} -{random.randint(100, 900)}.{random.randint(0, 99)}\n")
# HTS full-context labels, French.
fr = "pau a p a p i p u pau".split()
H = timed(fr, [0.15, 0.12, 0.04, 0.12, 0.04, 0.12, 0.04, 0.12, 0.15])
with open("short_p.lab", "w") as f:
    for k, (p, s, e) in enumerate(H):
        prev2 = H[k - 2][0] if k >= 2 else "xx"
        prev = H[k - 1][0] if k >= 1 else "xx"
        nxt = H[k + 1][0] if k + 1 < len(H) else "xx"
        nxt2 = H[k + 2][0] if k + 2 < len(H) else "xx"
        f.write(f"{round(s * 1e7)} {round(e * 1e7)} {prev2}^{prev}-{p}+{nxt}={nxt2}@1_1/A:0_0_0/B:1-1-1\n")
# Native RON with an audio file beside it.
R = timed("_ b o~ Z u R _".split())
with open("bonjour.ron", "w") as f:
    f.write('PhonemeScript(language: "fr", alphabet: Sampa, audio: Some("bonjour.wav"),\n  phones: [\n')
    for p, s, e in R:
        f.write(f'    (phone: "{p}", start: {s}, end: {e}),\n')
    f.write("  ])\n")
# Bad files.
open("bad_overlap.lab", "w").write("0 1000000 sil\n1000000 2000000 a\n1500000 2500000 p\n")
open("bad_number.pho", "w").write("_ 100\na 0x\n")
open("bad_unsorted.lab", "w").write("0 1000000 sil\n2000000 3000000 a\n1000000 2000000 p\n")
open("bad_zero.pho", "w").write("_ 100\na 120\np 0\n")
bad = textgrid_long([("phones", [("_", 0, 0.1), ("a", 0.1, 0.3), ("p", 0.25, 0.4)])], 0.4)
open("bad_overlap.TextGrid", "w").write(bad)
open("bad_number.TextGrid", "w").write(textgrid_long([("phones", A)], A[-1][2]).replace("xmax = 0.", "xmax = 0,", 3))
open("bad_empty_tier.TextGrid", "w").write(textgrid_short([("phones", [("_", 0, 0.5)])], 0.5))
pts = 'File type = "ooTextFile"\nObject class = "TextGrid"\n\nxmin = 0 \nxmax = 1 \ntiers? <exists> \nsize = 1 \nitem []: \n    item [1]:\n        class = "TextTier" \n        name = "events" \n        xmin = 0 \n        xmax = 1 \n        points: size = 1 \n        points [1]:\n            number = 0.5 \n            mark = "click" \n'
open("bad_points_only.TextGrid", "w").write(pts)
open("bad_not_textgrid.TextGrid", "w").write("\n".join(lines) + "\n")
