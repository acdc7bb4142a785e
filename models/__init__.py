"""Physics and control design of the EPS (numpy/scipy only, no FMI).

column: steering column; tire: modified LuGre tire; control: LQR and observers;
profiles: input signals; reference: the monolithic reference simulator.
"""
