#!/usr/bin/env python3
import re,sys,glob
# Usage: python3 scripts/long_functions.py LIMIT PATH... (prints functions longer than LIMIT lines,
# counted from the `fn` line to its closing brace).
lim=int(sys.argv[1]); paths=sys.argv[2:]
for f in sorted(set(sum([glob.glob(p+'/**/*.rs',recursive=True) if not p.endswith('.rs') else [p] for p in paths],[]))):
    L=open(f).read().split('\n'); i=0
    while i<len(L):
        m=re.match(r'^(\s*)(?:pub(?:\([^)]*\))? )?(?:async )?(?:const )?fn (\w+)',L[i])
        if m:
            ind=m.group(1); depth=0; started=False; j=i
            while j<len(L):
                c=re.sub(r"b?'(\\.|[^'\\])'",'',L[j]); c=re.sub(r'"(\\.|[^"\\])*"','',c).split('//')[0]
                depth+=c.count('{')-c.count('}')
                if '{' in c: started=True
                if started and depth<=0: break
                if not started and c.rstrip().endswith(';'): break
                j+=1
            n=j-i+1
            if n>lim: print(n,f,m.group(2))
            i=j
        i+=1
