"""The studio: the thesis's interactive simulator (Ch. 5.2, Appendix A, Fig. A.1) as a live browser page.

    python -m tools.studio            # or: studio;  then open the printed URL

A local web server (stdlib ``http.server`` + server-sent events, a hand-drawn canvas page, nothing
downloaded) that flies the real SITL + companion pipeline in process, streams it live, saves the CLI's
logs and report, replays finished flights and attaches read-only to a flight in progress (field mode).
"""
