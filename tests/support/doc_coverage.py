#!/usr/bin/env python3
"""Counts the public entities of cadfit headers and how many carry a `///` comment.

Usage: python3 tests/support/doc_coverage.py [-v | -a] [--require-all] PATH...   (a PATH is a
header or a folder; folders skip detail/). -v lists the undocumented entities, -a every entity;
--require-all lists the undocumented ones and exits 1 when there is any (CI's `docs` step).

An entity is a declaration at namespace scope (outside `namespace detail` and unnamed namespaces)
or in the public part of a class: a type, alias, concept, function, data member or enumeration.
It is documented when a `///` line is among the comment lines just above it, or a `///<` trails
it. A heuristic scanner (braces, parentheses, access specifiers), not a C++ parser: forward
declarations, `= delete`, deduction guides, static_assert and using-declarations are not counted.
"""
import re, sys, os

def strip_code(line):
    out = []; i = 0; n = len(line)
    while i < n:
        c = line[i]
        if c == '/' and i + 1 < n and line[i+1] == '/':
            break
        if c in '"\'':
            q = c; out.append(' '); i += 1
            while i < n and line[i] != q:
                if line[i] == '\\': i += 1
                i += 1
            i += 1; out.append(' '); continue
        out.append(c); i += 1
    return ''.join(out)

def strip_template(h):
    h = h.strip()
    while h.startswith('template'):
        j = h.find('<')
        if j < 0: break
        d = 0
        for k in range(j, len(h)):
            if h[k] == '<': d += 1
            elif h[k] == '>':
                d -= 1
                if d == 0: break
        h = h[k+1:].strip()
    if h.startswith('requires'):
        # requires clause up to the next declaration keyword-ish; crude: drop balanced parens
        pass
    return h

def name_of(h):
    h2 = re.sub(r'<[^<>]*>', '', h)
    h2 = re.sub(r'<[^<>]*>', '', h2)
    m = re.match(r'(?:enum\s+class|enum|struct|class|union|concept)\s+(\w+)', re.sub(r'^(constexpr|inline|static|\s)+', '', h2))
    if m: return m.group(1)
    m = re.match(r'using\s+(\w+)', h2)
    if m: return m.group(1)
    m = re.search(r'(operator\s*\S+?|~?\w+)\s*\(', h2)
    if m and not re.search(r'=\s*[^=]*$', h2[:m.start()]): return m.group(1)
    m = re.search(r'(\w+)\s*(?:=|\{|\[|$)', h2)
    return m.group(1) if m else h2[:30]

SKIP = re.compile(r'^(namespace\b|static_assert\b|using\s+namespace\b|using\s+[\w:]+::\w+\s*$|friend\s+(struct|class)\b|extern\b|typedef\b)')

def classify(head):
    h = ' '.join(head.split())
    if not h: return None
    h = strip_template(h)
    if not h or SKIP.match(h): return None
    if re.match(r'^(struct|class|union)\s+\w+\s*$', h): return None  # forward declaration
    if re.search(r'\)\s*->\s*[\w:]+\s*<', h) and not re.search(r'\bauto\b', h): return None  # deduction guide
    if re.search(r'=\s*delete\s*$', h): return None
    return name_of(h)

def is_init(h):
    depth = 0
    for k, ch in enumerate(h):
        if ch in '(<[': depth += 1
        elif ch in ')>]': depth -= 1
        elif ch == '=' and depth == 0 and 'operator' not in h[max(0, k-10):k] and h[k+1:k+2] != '=' and h[k-1:k] not in '<>!=':
            return True
    m = re.search(r'(\w+)$', h)
    return bool(m) and m.group(1) not in ('const', 'noexcept', 'override', 'final', 'mutable', 'try') and not h.startswith('requires') and '(' not in h

def scan(path):
    lines = open(path, encoding='utf-8').read().split('\n')
    code = []
    for l in lines:
        s = l.strip()
        code.append('' if s.startswith('#') else strip_code(l))
    def documented(start, end):
        for k in range(start, end + 1):
            if '///<' in lines[k]: return True
        k = start - 1
        while k >= 0 and lines[k].strip().startswith('//'):
            if lines[k].strip().startswith('///'): return True
            k -= 1
        return False
    # scope: dict(kind, access)
    stack = [dict(kind='ns', access='public')]
    buf = []; start = None; paren = 0; after_block = False
    ents = []
    def counting():
        t = stack[-1]
        return t['kind'] in ('ns', 'class') and t['access'] == 'public'
    def entity_scope():
        return stack[-1]['kind'] in ('ns', 'class')
    def finish(end_line, head):
        if counting():
            nm = classify(head)
            if nm: ents.append((start + 1, nm, documented(start, end_line)))
    for i, l in enumerate(code):
        j = 0
        while j < len(l):
            c = l[j]; j += 1
            if stack[-1]['kind'] not in ('ns', 'class'):
                if c == '{': stack.append(dict(kind='opaque', access='private'))
                elif c == '}':
                    top = stack.pop()
                    if top.get('saved') is not None:
                        buf, start = top['saved']; buf.append('{}'); continue
                    if entity_scope():
                        after_block = True; buf = []; start = None; paren = 0
                continue
            if c.isspace():
                if buf: buf.append(' ')
                continue
            if after_block:
                after_block = False
                if c == ';': continue
            if c == '}' and paren == 0:
                top = stack.pop()
                if top.get('saved') is not None:
                    buf, start = top['saved']; buf.append('{}'); continue
                after_block = True; buf = []; start = None; continue
            if start is None: start = i
            if c in '([': paren += 1
            elif c in ')]': paren -= 1
            if paren == 0 and c == ';':
                finish(i, ''.join(buf)); buf = []; start = None; continue
            if paren == 0 and c == ':' and stack[-1]['kind'] == 'class' and ''.join(buf).strip() in ('public', 'private', 'protected') and not (j < len(l) and l[j] == ':'):
                stack[-1]['access'] = 'public' if ''.join(buf).strip() == 'public' else 'private'
                buf = []; start = None; continue
            if paren == 0 and c == '{':
                head = ' '.join(''.join(buf).split())
                h = strip_template(head)
                m = re.match(r'^namespace\s*([\w:]*)', h)
                if m:
                    kind = 'opaque' if 'detail' in m.group(1) or m.group(1) == '' else 'ns'
                    stack.append(dict(kind=kind, access='public'))
                elif re.match(r'^(struct|class|union)\b', h) and '(' not in h.split(':')[0]:
                    finish(i, head)
                    stack.append(dict(kind='class', access='private' if h.startswith('class') else 'public'))
                elif re.match(r'^enum\b', h):
                    finish(i, head); stack.append(dict(kind='opaque', access='private'))
                elif is_init(h):
                    stack.append(dict(kind='init', access='private', saved=(buf, start)))
                    buf = []; start = None; continue
                else:
                    finish(i, head); stack.append(dict(kind='opaque', access='private'))
                buf = []; start = None; continue
            buf.append(c)
    return ents

def main():
    args = sys.argv[1:]
    require = '--require-all' in args
    verbose = '-v' in args or require; args = [a for a in args if a not in ('-v', '-a', '--require-all')]
    tot = [0, 0]
    for a in args:
        files = [a] if os.path.isfile(a) else sorted(os.path.join(r, f) for r, _, fs in os.walk(a) for f in fs if f.endswith('.hpp') and '/detail' not in r)
        n = d = 0
        for f in files:
            es = scan(f)
            for ln, nm, ok in es:
                n += 1; d += ok
                if (verbose and not ok) or "-a" in sys.argv: print(f'  {f}:{ln}: {nm}')
        tot[0] += n; tot[1] += d
        print(f'{a}: {d}/{n} documented')
    print(f'total: {tot[1]}/{tot[0]}')
    if require and tot[1] != tot[0]:
        print(f'doc_coverage: {tot[0] - tot[1]} public entities have no /// comment', file=sys.stderr)
        sys.exit(1)
main()
