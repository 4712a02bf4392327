; sld laser job: {source}
; machine {machine}, {mode} at {power_percent}% (S{power}), {feed} mm/min, {passes} pass(es)
; bounds X{min_x}..{max_x} Y{min_y}..{max_y} mm
G21 G90 G94
{mode} S0
{{job}}
; end of job
