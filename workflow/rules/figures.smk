rule figure:
    """The paper's Figure 2/3 layout for one component."""
    input:
        twin=store("twin.zarr"),
        moments=store("moments.zarr"),
    output:
        figure=report(
            f"{RESULTS}/figures/x{{component}}.png",
            caption="../report/figure.rst",
            category="Figures",
            labels={"component": "x_{component}"},
        ),
    log:
        f"{RESULTS}/logs/figure_{{component}}.log",
    threads: 1
    resources:
        mem_mb=1000,
        runtime=5,
    conda:
        "../envs/depi.yaml"
    script:
        "../scripts/step.py"
