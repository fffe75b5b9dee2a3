"""Differential fuzz of the in-place writer (issue 29): another checkout's
muscleopt/io/xml_edit.py (default /work/main's, the code before the fast
locator) against this tree's, on generated documents with comments, CDATA,
processing instructions, '>' in attributes, self-closing and split values,
namespaces, colon names, DOCTYPE, UTF-16 and Latin-1: the bytes written, or
the error, must be the same.

    PYTHONPATH=. python benchmarks/fuzz_xml_edit.py SEED COUNT [OLD_XML_EDIT.py]
"""
import importlib.util, random, sys
import muscleopt.io.xml_edit as new
import muscleopt.io.xml as xml
OLD = sys.argv[3] if len(sys.argv) > 3 else "/work/main/muscleopt/io/xml_edit.py"
spec = importlib.util.spec_from_file_location("old_xml_edit", OLD)
old = importlib.util.module_from_spec(spec); sys.modules["old_xml_edit"] = old; spec.loader.exec_module(old)

def owners(root):
    return {n.get("name"): n for n in root.iter() if isinstance(n.tag, str) and n.get("name")}

R = random.Random(int(sys.argv[1]) if len(sys.argv) > 1 else 0)
WS = [" ", "\n", "\r\n", "\r", "\t", ""]
def ws(): return "".join(R.choice(WS) for _ in range(R.randint(0, 2)))
def misc():
    return R.choice(["", "", "<!-- c <v>1</v> -->", "<?p <v/> ?>", "<!-- <?x ?> -->", "<!---->",
                     "<!-- <!DOCTYPE x> -->", "<![CDATA[ <v>2</v> ]]>", "<!-- ]]> -->", "<?q ?>"])
def value_el(tag):
    k = R.randint(0, 9)
    if k == 0: return f"<{tag}/>"
    if k == 1: return f"<{tag} a='x>y' b=\"/>\" />"
    if k == 2: return f"<{tag}>{ws()}{misc()}{ws()}1.5{ws()}{misc()}</{tag}>"
    if k == 3: return f"<{tag}><![CDATA[ 1.5 ]]></{tag}>"
    if k == 4: return f"<{tag}>1.{misc()}5</{tag}>"
    if k == 5: return f"<{tag}><x/></{tag}>"
    if k == 6: return f"<{tag}>{ws()}</{tag}>"
    if k == 7: return f"<{tag} u='m>'>{ws()}2.5{ws()}</{tag}   >"
    if k == 8: return f"<{tag}>&#49;.5</{tag}>"
    return f"<{tag}>0.25</{tag}>"
def owner(name, tags):
    body = "".join(ws() + misc() + (value_el(t) if R.random() < 0.8 else "") for t in tags)
    if R.random() < 0.1 and not body: return f"<m name='{name}'{ws()}/>"
    extra = R.choice(["", "<w/>", "<w><v>9</v></w>", f"<n name='{name}x'><v>3</v></n>"])
    return f"<m{' ' + ws() if R.random()<0.3 else ''} name='{name}' k='1 > 0'>{ws()}{extra}{body}{ws()}</m>"
def document():
    names = [f"m{i}" for i in range(R.randint(1, 5))]
    tags = R.sample(["v", "u", "t"], R.randint(1, 3))
    prolog = R.choice(["", "<?xml version='1.0'?>", "<?xml version='1.0' encoding='UTF-8'?>",
                       "<?xml version='1.0' encoding='ISO-8859-1'?>", "<!DOCTYPE r>", "<!-- p -->"])
    root = R.choice(["r", "a:r xmlns:a='u'", "r xmlns='u'", "O::r"])
    rt = root.split()[0]
    body = "".join(ws() + misc() + owner(n, tags) for n in names)
    doc = f"{prolog}{ws()}<{root}>{body}{ws()}</{rt}>{ws()}{misc()}"
    data = doc.encode()
    if R.random() < 0.05: data = doc.encode("utf-16")
    if R.random() < 0.05 and "ISO" in prolog: data = data.replace(b"<m ", b"<m\xe9 ", 1)
    values = {n: {t: R.choice([0.5, 1e-3, float("inf"), 2.0]) for t in R.sample(tags, R.randint(0, len(tags)))} for n in R.sample(names, R.randint(1, len(names)))}
    if R.random() < 0.03: values = {n: {"v": float("nan")} for n in names}
    if R.random() < 0.03: values["nobody"] = {"v": 1.0}
    return data, values

def run(module, fn, data, values):
    xml._shared = None
    try:
        return getattr(module, fn)(data, "d.xml", owners, values)
    except Exception as e:
        return f"{type(e).__name__}: {e}"

diffs = 0; kinds = {}
import collections
stats = collections.Counter()
_s, _r = new._scanned, new._read_back_in_place
def scanned(*a):
    stats["scanned"] += 1; return _s(*a)
def rb(*a):
    r = _r(*a); stats[f"readback {r}"] += 1; return r
new._scanned, new._read_back_in_place = scanned, rb
for i in range(int(sys.argv[2]) if len(sys.argv) > 2 else 3000):
    data, values = document()
    for fn in ("write_child_values",):
        a, b = run(old, fn, data, values), run(new, fn, data, values)
        key = "bytes" if isinstance(a, bytes) else a[:70]
        kinds[key] = kinds.get(key, 0) + 1
        if a != b:
            diffs += 1
            if diffs < 5: print("DIFF", data, values, "\n old:", a, "\n new:", b)
    # attribute writes
    avals = {n: {"k": "2", "z": "3"} for n in values}
    a, b = run(old, "write_attribute_values", data, avals), run(new, "write_attribute_values", data, avals)
    if a != b:
        diffs += 1
        if diffs < 5: print("ADIFF", data, avals, "\n old:", a, "\n new:", b)
print("diffs", diffs, stats)
for k, v in sorted(kinds.items(), key=lambda x: -x[1])[:15]: print(v, k)
