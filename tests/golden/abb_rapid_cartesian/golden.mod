MODULE golden
    ! cartesian
    ! ofpcomp: robtargets = TCP in the work object (mm, quaternion q1 = w first); confdata cf1,cf4,cf6 = quadrants of axes 1,4,6, cfx = arm configuration
    ! loaddata: mass from the cell, centre of gravity halfway to the TCP (an estimate: identify the load on the robot, LoadIdentify)
    PERS tooldata golden_tool:=[TRUE,[[0.0000,0.5000,250.0000],[0.92387953,0.00000000,-0.38268343,0.00000000]],[5,[0.0,0.2,125.0],[1,0,0,0],0,0,0]];
    PERS wobjdata golden_wobj:=[FALSE,TRUE,"",[[1500.0000,-20.5000,300.2500],[0.92387719,0.00147414,-0.00127852,0.38268411]],[[0,0,0],[1,0,0,0]]];
    PROC main()
        golden_path;
    ENDPROC
    PROC golden_path()
        golden_001_path;
        golden_002_path;
        golden_003_path;
    ENDPROC
ENDMODULE
