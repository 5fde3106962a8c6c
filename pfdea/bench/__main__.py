from pfdea.bench import main

main()
