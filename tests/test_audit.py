"""The paper's published tables, recomputed from their own columns."""

from trexbook import audit


def test_audit_finds_the_halfcheetah_ras_unweighted():
    a = audit.audit()
    hc = a[a.env == "MO-HalfCheetah"]
    assert (hc["dR1 ok"] & hc["dR2 ok"] & hc["dR ok"]).all()
    assert hc["RAS matches"].str.contains("unweighted").all()
    assert (a[a.env == "MO-Swimmer"]["RAS ok"]).all()
