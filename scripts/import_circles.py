#!/usr/bin/env python3
"""Import circles between the rooms (top-level modules) and between files of a crate."""
import re,os,sys,glob
root=sys.argv[1]  # e.g. server/src
files=[f for f in glob.glob(root+'/**/*.rs',recursive=True)]
def mod_of(f):
    rel=os.path.relpath(f,root)[:-3].split('/')
    if rel[-1]=='mod': rel=rel[:-1]
    if rel in (['lib'],['main']): rel=[]
    return rel
mods={tuple(mod_of(f)):f for f in files}
def strip_tests(src):
    src="\n".join(l for l in src.split("\n") if not l.strip().startswith("//"))
    i=src.find('#[cfg(test)]')
    return src if i<0 else src[:i]
edges={}
for f in files:
    src=strip_tests(open(f).read())
    me=tuple(mod_of(f))
    tg=set()
    for m in re.finditer(r'crate::((?:\w+::)*\w+)',src):
        parts=m.group(1).split('::')
        # longest module prefix
        for k in range(len(parts),0,-1):
            if tuple(parts[:k]) in mods:
                tg.add(tuple(parts[:k])); break
    # `use super::x` and `super::`
    for m in re.finditer(r'super::(\w+)',src):
        parent=me[:-1] if os.path.basename(f)!='mod.rs' else me[:-1]
        cand=parent+(m.group(1),)
        tg.add(cand if cand in mods else parent)
    tg.discard(me); edges[me]=tg
def scc(nodes,adj):
    idx={};low={};st=[];on=set();out=[];c=[0]
    sys.setrecursionlimit(10000)
    def dfs(v):
        idx[v]=low[v]=c[0];c[0]+=1;st.append(v);on.add(v)
        for w in adj.get(v,()):
            if w not in idx: dfs(w);low[v]=min(low[v],low[w])
            elif w in on: low[v]=min(low[v],idx[w])
        if low[v]==idx[v]:
            comp=[]
            while True:
                w=st.pop();on.discard(w);comp.append(w)
                if w==v:break
            out.append(comp)
    for v in nodes:
        if v not in idx: dfs(v)
    return [c for c in out if len(c)>1]
# a module's parent (mod.rs) referencing its children is not a circle: drop parent->child edges
adj={v:{w for w in t if not (len(w)>len(v) and w[:len(v)]==v)} for v,t in edges.items()}
fc=scc(list(mods),adj)
print('file circles:',len(fc))
for c in fc: print('  ','  '.join('::'.join(x) or 'lib' for x in sorted(c)))
rooms={}
for v,t in adj.items():
    if not v: continue
    r=v[0]; rooms.setdefault(r,set()).update(w[0] for w in t if w and w[0]!=r)
rc=scc(list(rooms),rooms)
print('room circles:',len(rc))
for c in rc: print('  ',' '.join(sorted(c)))
if '-v' in sys.argv:
    for r in sorted(rooms): print(r,'->',' '.join(sorted(rooms[r])))
