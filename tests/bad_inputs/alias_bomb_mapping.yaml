# expect: alias bomb
m0: &m0 {a: 1, b: 2, c: 3, d: 4, e: 5, f: 6, g: 7, h: 8, i: 9, j: 10}
m1: &m1 {k0: *m0, k1: *m0, k2: *m0, k3: *m0, k4: *m0, k5: *m0, k6: *m0, k7: *m0, k8: *m0, k9: *m0}
m2: &m2 {k0: *m1, k1: *m1, k2: *m1, k3: *m1, k4: *m1, k5: *m1, k6: *m1, k7: *m1, k8: *m1, k9: *m1}
m3: &m3 {k0: *m2, k1: *m2, k2: *m2, k3: *m2, k4: *m2, k5: *m2, k6: *m2, k7: *m2, k8: *m2, k9: *m2}
m4: &m4 {k0: *m3, k1: *m3, k2: *m3, k3: *m3, k4: *m3, k5: *m3, k6: *m3, k7: *m3, k8: *m3, k9: *m3}
m5: &m5 {k0: *m4, k1: *m4, k2: *m4, k3: *m4, k4: *m4, k5: *m4, k6: *m4, k7: *m4, k8: *m4, k9: *m4}
m6: &m6 {k0: *m5, k1: *m5, k2: *m5, k3: *m5, k4: *m5, k5: *m5, k6: *m5, k7: *m5, k8: *m5, k9: *m5}
